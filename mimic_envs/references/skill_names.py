"""What a skill may be called: CamelCase (the env id's part), at most 64 characters and not a
Windows device name (it becomes a file name), and not a reserved name."""

from __future__ import annotations

import re
from typing import Any

__all__ = [
    "CAMEL_CASE",
    "DEVICE_NAMES",
    "MAX_SKILL_NAME",
    "RESERVED_SKILLS",
    "SKILL_NAME",
    "check_skill_name",
    "check_stored_name",
    "refuse_reserved",
    "skill_name_error",
]

CAMEL_CASE = re.compile(r"^[A-Z][A-Za-z0-9]*$")
"""A stored reference's name: CamelCase of any length. Files saved before the length and
device-name rules keep loading, listing and being removed under their names; only a new name
(:data:`SKILL_NAME`) must follow every rule."""
MAX_SKILL_NAME = 64
"""Longest skill name: it is a file name, under Windows' 260-character path limit."""
DEVICE_NAMES = re.compile(r"^(?i:con|prn|aux|nul|com[0-9]|lpt[0-9])$")
"""Names Windows keeps for devices: ``Con.npz`` would not be a file there."""
SKILL_NAME = re.compile(
    rf"^(?!{DEVICE_NAMES.pattern[1:-1]}$)[A-Z][A-Za-z0-9]{{0,{MAX_SKILL_NAME - 1}}}$"
)
"""Skill names are CamelCase: letters and digits, starting upper-case (the env id's part), at
most :data:`MAX_SKILL_NAME` long and not a Windows device name (:func:`skill_name_error`)."""


RESERVED_SKILLS = frozenset({"Custom"})
"""``Mimic<Robot>-Custom-v0`` loads any file given as ``reference=PATH``; no skill takes it."""


def skill_name_error(skill: Any) -> str | None:
    """Why ``skill`` is no skill name (one line with the fix), or None when it is one."""
    if isinstance(skill, str) and SKILL_NAME.match(skill):
        return None
    if not isinstance(skill, str) or not CAMEL_CASE.match(skill):
        return (
            f"skill name {skill!r} is not CamelCase (letters and digits, starting upper-case), "
            "e.g. 'FrontFlip'"
        )
    if len(skill) > MAX_SKILL_NAME:
        return (
            f"skill name {skill[:24]!r}... is {len(skill)} characters long; at most "
            f"{MAX_SKILL_NAME} (it becomes a file name): choose a shorter one"
        )
    return (
        f"skill name {skill!r} is a Windows device name (Con, Prn, Aux, Nul, Com0-9, Lpt0-9), "
        "which no file may take there: choose another name"
    )


def check_skill_name(skill: str) -> None:
    """Raise ``ValueError`` unless ``skill`` is a skill name (:data:`SKILL_NAME`:
    CamelCase, at most 64 characters, not a Windows device name)."""
    problem = skill_name_error(skill)
    if problem is not None:
        raise ValueError(f"{problem}; it becomes the env id Mimic<Robot>-<Skill>-v0")


def check_stored_name(skill: str) -> None:
    """Raise ``ValueError`` unless ``skill`` can name a stored reference (:data:`CAMEL_CASE`:
    a name saved before the length and device-name rules still loads and can be removed)."""
    if not isinstance(skill, str) or not CAMEL_CASE.match(skill):
        problem = skill_name_error(skill)
        raise ValueError(f"{problem}; it becomes the env id Mimic<Robot>-<Skill>-v0")


def refuse_reserved(skill: str) -> None:
    """Raise ``ValueError`` when ``skill`` is a name no reference may take
    (:data:`RESERVED_SKILLS`)."""
    if skill in RESERVED_SKILLS:
        raise ValueError(
            f"skill name {skill!r} is reserved (Mimic<Robot>-{skill}-v0 loads any file given as "
            "reference=PATH); choose another name"
        )
