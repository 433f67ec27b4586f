"""What a skill may be called in the registry: CamelCase, not reserved, and no two names of
one folder that differ only in case (a case-insensitive file system, macOS or Windows, would
make them one file); and which files of a robot's folder are references."""

from __future__ import annotations

import os
from pathlib import Path

from mimic_envs.references.reference import SKILL_NAME
from mimic_envs.references.registry_files import ReferenceExistsError

__all__ = [
    "RESERVED_SKILLS",
    "SkillNameCaseError",
    "case_twins",
    "check_skill_name",
    "is_reference_file",
    "reference_files",
    "refuse_reserved",
]

RESERVED_SKILLS = frozenset({"Custom"})
"""``Mimic<Robot>-Custom-v0`` loads any file given as ``reference=PATH``; no skill takes it."""


class SkillNameCaseError(ReferenceExistsError):
    """The skill name differs only in case from an existing reference's (``Myflip`` and
    ``MyFlip``); refused whatever ``overwrite`` says, as a case-insensitive file system would
    make them one file."""


def check_skill_name(skill: str) -> None:
    """Raise ``ValueError`` unless ``skill`` is CamelCase (:data:`~.reference.SKILL_NAME`)."""
    if not isinstance(skill, str) or not SKILL_NAME.match(skill):
        raise ValueError(
            f"skill name {skill!r} is not CamelCase (letters and digits, starting upper-case), "
            "e.g. 'FrontFlip'; it becomes the env id Mimic<Robot>-<Skill>-v0"
        )


def reference_files(folder: Path) -> list[Path]:
    """The reference files of one robot's folder, sorted: regular ``*.npz`` files only (a
    folder named ``X.npz`` is not a reference). Empty when the folder cannot be listed."""
    try:
        names = os.listdir(folder)
    except OSError:
        return []
    return sorted(folder / n for n in names if n.endswith(".npz") and (folder / n).is_file())


def is_reference_file(path: Path) -> bool:
    """Whether ``path`` is a regular file under exactly that name: on a case-insensitive file
    system ``Myflip.npz`` opens ``MyFlip.npz``, which is not the reference ``Myflip``."""
    try:
        return path.is_file() and path.name in os.listdir(path.parent)
    except OSError:
        return False


def case_twins(folder: Path, skill: str) -> list[str]:
    """Skills of ``folder`` whose name differs from ``skill`` only in case."""
    low = skill.lower()
    return [p.stem for p in reference_files(folder) if p.stem.lower() == low and p.stem != skill]


def refuse_reserved(skill: str) -> None:
    """Raise ``ValueError`` when ``skill`` is a name no reference may take
    (:data:`RESERVED_SKILLS`)."""
    if skill in RESERVED_SKILLS:
        raise ValueError(
            f"skill name {skill!r} is reserved (Mimic<Robot>-{skill}-v0 loads any file given as "
            "reference=PATH); choose another name"
        )
