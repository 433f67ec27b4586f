"""The registry of best reward programs: what ``gym.make("Eureka{Robot}-{Skill}-v0")`` uses.

A reward search (:mod:`reference_gen.eureka.search`) registers its best program here; from then
on the ``Eureka…`` env of that robot and skill uses it unless ``reward=`` says otherwise (before
that, the skill's hand-written reward). The programs live beside the user's references, in the
same user folder (``$MIMIC_HOME``, default ``$XDG_DATA_HOME/mimicagent``,
i.e. ``~/.local/share/mimicagent``)::

    <MIMIC_HOME>/references/<robot>/<Skill>.npz        the references (mimic_envs.references)
    <MIMIC_HOME>/eureka/<robot>/<Skill>/reward.py      the registered reward program
    <MIMIC_HOME>/eureka/<robot>/<Skill>/meta.json      where it came from (run, fitness, ...)
    <MIMIC_HOME>/eureka/<robot>/<Skill>/reward.1.py    a program it replaced (+ meta.1.json)

Writes are atomic (temporary file, fsync, rename), and a registered program is never
overwritten silently: registering a different one needs ``replace=True``, and the old one is
then kept as the next numbered backup.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from mimic_envs.ground.files import FILE_MODE, json_default, write_text_atomic
from mimic_envs.references import mimic_home
from mimic_envs.references.skill_names import skill_name_error
from mimic_envs.robots import normalize_name
from reference_gen.eureka.reward_program import static_problems

__all__ = [
    "META_FILE",
    "REWARD_FILE",
    "RewardExistsError",
    "eureka_dir",
    "register_reward",
    "registered_meta",
    "registered_reward",
]

REWARD_FILE = "reward.py"
META_FILE = "meta.json"


class RewardExistsError(FileExistsError):
    """A different program is registered already; pass ``replace=True`` to replace it."""


def eureka_dir() -> Path:
    """The folder of registered reward programs: ``mimic_home() / "eureka"``."""
    return mimic_home() / "eureka"


def _folder(robot: str, skill: str) -> Path:
    # the same path as mimic_envs.envs.registration.eureka_reward_path, which must not import us
    if skill_name_error(skill) is not None:
        raise ValueError(skill_name_error(skill))
    return eureka_dir() / normalize_name(robot) / skill


def registered_reward(robot: str, skill: str) -> Path | None:
    """The registered reward program of ``robot``'s ``skill``, or ``None`` if there is none."""
    path = _folder(robot, skill) / REWARD_FILE
    return path if path.is_file() else None


def registered_meta(robot: str, skill: str) -> dict[str, Any] | None:
    """The ``meta.json`` of the registered program (``None``: none, or unreadable)."""
    path = _folder(robot, skill) / META_FILE
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return meta if isinstance(meta, dict) else None


def _write_new(path: Path, text: str) -> None:
    """Create ``path`` with ``text``; fails if it exists (a backup never replaces a backup)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, FILE_MODE)
    with os.fdopen(fd, "w", encoding="utf-8") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())


def _backup(folder: Path) -> int:
    """Copy the current program and meta to the first free ``reward.<k>.py`` / ``meta.<k>.json``."""
    old = (folder / REWARD_FILE).read_text(encoding="utf-8")
    meta = folder / META_FILE
    old_meta = meta.read_text(encoding="utf-8") if meta.is_file() else None
    k = 1
    while True:
        program = folder / f"reward.{k}.py"
        if not program.exists() and not (folder / f"meta.{k}.json").exists():
            try:
                _write_new(program, old)
            except FileExistsError:  # a concurrent backup took this number
                k += 1
                continue
            if old_meta is not None:
                _write_new(folder / f"meta.{k}.json", old_meta)
            return k
        k += 1


def register_reward(
    robot: str,
    skill: str,
    source: str,
    meta: dict[str, Any] | None = None,
    replace: bool = False,
) -> Path:
    """Register ``source`` as the reward program of ``robot``'s ``skill``; returns its path.

    Args:
        robot: ``"go2"`` or ``"go2w"`` (any spelling :func:`mimic_envs.robots.normalize_name`
            takes).
        skill: the CamelCase skill name, as in the env id.
        source: the program (it must pass the static check of
            :func:`~reference_gen.eureka.reward_program.static_problems`; a search registers
            only programs it has trained with).
        meta: JSON-serializable facts kept beside it in ``meta.json`` (run folder, fitness,
            iteration, model, ...); ``robot``, ``skill`` and ``backup_of_previous`` are added.
        replace: replace a different registered program; the old one (and its meta) is kept
            as the next numbered backup ``reward.<k>.py`` / ``meta.<k>.json``.

    Registering the same source again writes nothing and returns the path.

    Raises:
        ValueError: unknown robot, a skill name that is not CamelCase, or a program with a
            static problem (the message names it).
        RewardExistsError: a different program is registered and ``replace`` is False.
    """
    folder = _folder(robot, skill)
    problems = static_problems(source)
    if problems:
        raise ValueError(f"refusing to register a reward program with a problem: {problems[0]}")
    target = folder / REWARD_FILE
    backup: int | None = None
    if target.is_file():
        if target.read_text(encoding="utf-8") == source:
            return target
        if not replace:
            raise RewardExistsError(
                f"a different reward program is registered for {normalize_name(robot)} "
                f"{skill} at {target}; pass replace=True to replace it (the old one is kept "
                "as a numbered backup)"
            )
        backup = _backup(folder)
    folder.mkdir(parents=True, exist_ok=True)
    info = dict(meta or {})
    info.update(robot=normalize_name(robot), skill=skill, backup_of_previous=backup)
    text = json.dumps(info, indent=2, default=json_default) + "\n"
    write_text_atomic(folder / META_FILE, text)
    write_text_atomic(target, source)
    from mimic_envs.envs.registration import register_envs

    register_envs()  # a user skill's Eureka id exists from now on, in this process too
    return target
