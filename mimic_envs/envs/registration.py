"""Gymnasium ids for the reference registry: ``Mimic{Robot}-{Skill}-v0``.

``import mimic_envs`` calls :func:`register_envs`, which registers one id per valid reference
(built-in and the user's, so a reference saved by ``mimic generate`` is an id in every new
process) plus ``MimicGo2-Custom-v0`` / ``MimicGo2W-Custom-v0``, which load any file given as
``reference=PATH``; each id has ``MimicEnv`` as its entry point and ``MimicVecEnv`` as its
vector entry point (``gym.make_vec(id, num_envs=N)``). Calling it again (after saving a reference
in this process, or on
re-import) registers only what is new and never warns about existing ids.
"""

from __future__ import annotations

import warnings

import gymnasium as gym

from mimic_envs.references import env_id, list_references
from mimic_envs.robots import ROBOT_NAMES

ENTRY_POINT = "mimic_envs.envs:MimicEnv"
VECTOR_ENTRY_POINT = "mimic_envs.envs:MimicVecEnv"
"""``gym.make_vec(id, num_envs=N)`` builds N robots in one process (:class:`MimicVecEnv`)."""
CUSTOM_SKILL = "Custom"
"""Reserved skill name: ``Mimic{Robot}-Custom-v0`` takes ``reference=PATH``."""


__all__ = [
    "CUSTOM_SKILL",
    "ENTRY_POINT",
    "VECTOR_ENTRY_POINT",
    "env_id",
    "register_envs",
    "registered_ids",
]


def _register(id_: str, kwargs: dict[str, str]) -> bool:
    existing = gym.registry.get(id_)
    if existing is not None:
        if (
            existing.entry_point == ENTRY_POINT
            and existing.kwargs == kwargs
            and existing.vector_entry_point == VECTOR_ENTRY_POINT
        ):
            return False
        if existing.entry_point != ENTRY_POINT:
            warnings.warn(
                f"gymnasium id {id_} is already registered by {existing.entry_point}; "
                "MimicAgent leaves it alone",
                stacklevel=3,
            )
            return False
        del gym.registry[id_]
    gym.register(
        id=id_, entry_point=ENTRY_POINT, vector_entry_point=VECTOR_ENTRY_POINT, kwargs=kwargs
    )
    return True


def register_envs() -> list[str]:
    """Register every valid registry reference and the two ``Custom`` ids (idempotent).

    Returns:
        The ids registered by this call (empty when nothing changed).
    """
    new = []
    for robot in ROBOT_NAMES:
        id_ = env_id(robot, CUSTOM_SKILL)
        if _register(id_, {"robot": robot}):
            new.append(id_)
    try:
        entries = list_references(include_invalid=False)
    except OSError as exc:  # an unreadable user folder must not break `import mimic_envs`
        warnings.warn(f"could not list references ({exc}); only the Custom ids exist", stacklevel=2)
        return new
    for e in entries:
        if e.skill == CUSTOM_SKILL:
            warnings.warn(
                f"reference {e.path} is named {CUSTOM_SKILL!r}, which is reserved for "
                "Mimic<Robot>-Custom-v0; rename it (mimic_envs.references.save(..., skill=...))",
                stacklevel=2,
            )
            continue
        if _register(e.env_id, {"robot": e.robot, "skill": e.skill}):
            new.append(e.env_id)
    return new


def registered_ids(include_custom: bool = False) -> list[str]:
    """Sorted ids currently registered for MimicAgent's imitation env."""
    ids = [k for k, s in gym.registry.items() if s.entry_point == ENTRY_POINT]
    if not include_custom:
        ids = [k for k in ids if not k.endswith(f"-{CUSTOM_SKILL}-v0")]
    return sorted(ids)
