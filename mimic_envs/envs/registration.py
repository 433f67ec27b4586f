"""Gymnasium ids for the reference registry: ``Mimic{Robot}-{Skill}-v0``.

``import mimic_envs`` calls :func:`register_envs`, which registers one id per reference
(built-in and the user's, so a reference saved by ``mimic generate`` is an id in every new
process) plus ``MimicGo2-Custom-v0`` / ``MimicGo2W-Custom-v0``, which load any file given as
``reference=PATH``; each id has ``MimicEnv`` as its entry point and ``MimicVecEnv`` as its
vector entry point (``gym.make_vec(id, num_envs=N)``). Calling it again (on re-import, or after
files appeared by other means) registers only what is new and never warns about existing ids.
A reference saved with :func:`mimic_envs.references.save` into the user registry is registered
at once, and :func:`mimic_envs.references.remove` unregisters it (:func:`sync_reference_ids`).

A user file that cannot be read (corrupt, or its meta names another skill) keeps its id too, so
that ``gym.make`` says why instead of gymnasium's ``NameNotFound``: the id's entry point is
:func:`unreadable_env`, which raises the file's error (one line: the file, its problem, and
``mimic remove`` or regenerating as the fix). When such a file shadows a built-in reference, the
built-in's id raises that error too: nothing falls back silently to the built-in while the
user's file is in the way. :func:`registered_ids` lists the usable ids only.

It also registers ``Eureka{Robot}-{Skill}-v0``, the Eureka baseline's envs (the same skill
rewarded by a reward program, no reference in the observation), for every built-in reference
(each ships a hand-written reward program) and every user reference with a reward program
registered by a reward search (:func:`eureka_reward_path`). Their entry points are strings into
``reference_gen.eureka.env``, imported only when such an env is made, so ``import mimic_envs``
never imports ``reference_gen``.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
from gymnasium.envs.registration import EnvSpec, load_env_creator

from mimic_envs.references import (
    ReferenceInfo,
    env_id,
    find,
    list_references,
    load,
    mimic_home,
)
from mimic_envs.references.skill_names import CAMEL_CASE
from mimic_envs.robots import ROBOT_NAMES, normalize_name

ENTRY_POINT = "mimic_envs.envs:MimicEnv"
VECTOR_ENTRY_POINT = "mimic_envs.envs:MimicVecEnv"
"""``gym.make_vec(id, num_envs=N)`` builds N robots in one process (:class:`MimicVecEnv`)."""
EUREKA_ENTRY_POINT = "reference_gen.eureka.env:EurekaEnv"
EUREKA_VECTOR_ENTRY_POINT = "reference_gen.eureka.env:EurekaVecEnv"
"""``Eureka{Robot}-{Skill}-v0``: the Eureka baseline's envs (see the module docstring)."""
UNREADABLE_ENTRY_POINT = "mimic_envs.envs.registration:unreadable_env"
UNREADABLE_VECTOR_ENTRY_POINT = "mimic_envs.envs.registration:unreadable_vec_env"
"""Entry points of the ids whose user file was unreadable when they were registered."""
_OURS = (ENTRY_POINT, EUREKA_ENTRY_POINT, UNREADABLE_ENTRY_POINT)
CUSTOM_SKILL = "Custom"
"""Reserved skill name: ``Mimic{Robot}-Custom-v0`` takes ``reference=PATH``."""


__all__ = [
    "CUSTOM_SKILL",
    "ENTRY_POINT",
    "EUREKA_ENTRY_POINT",
    "EUREKA_VECTOR_ENTRY_POINT",
    "UNREADABLE_ENTRY_POINT",
    "UNREADABLE_VECTOR_ENTRY_POINT",
    "VECTOR_ENTRY_POINT",
    "env_id",
    "eureka_env_id",
    "eureka_reward_path",
    "register_envs",
    "registered_eureka_ids",
    "registered_ids",
    "sync_reference_ids",
    "unreadable_env",
    "unreadable_vec_env",
    "warn_id_mismatch",
]


def eureka_reward_path(robot: str, skill: str) -> Path:
    """Where a reward search registers the best program of a skill (its Eureka id needs one,
    unless the skill is built in): ``mimic_home()/eureka/<robot>/<Skill>/reward.py``; written
    by :func:`reference_gen.eureka.registered.register_reward`."""
    return mimic_home() / "eureka" / robot / skill / "reward.py"


def eureka_env_id(robot: str, skill: str) -> str:
    """The Eureka baseline's id of a robot's skill: ``"EurekaGo2W-FrontFlip-v0"``."""
    return "Eureka" + env_id(robot, skill).removeprefix("Mimic")


def unreadable_env(*, robot: str, skill: str, eureka: bool = False, **kwargs: Any) -> Any:
    """Entry point of an id whose user reference could not be read when it was registered:
    raises the file's error (``InvalidReferenceError``, one line naming the file, its problem
    and the fix), or builds the env when the file was repaired since."""
    load(robot, skill)
    entry = EUREKA_ENTRY_POINT if eureka else ENTRY_POINT
    return load_env_creator(entry)(robot=robot, skill=skill, **kwargs)


def unreadable_vec_env(*, robot: str, skill: str, eureka: bool = False, **kwargs: Any) -> Any:
    """Vector entry point of such an id (:func:`unreadable_env`)."""
    load(robot, skill)
    entry = EUREKA_VECTOR_ENTRY_POINT if eureka else VECTOR_ENTRY_POINT
    return load_env_creator(entry)(robot=robot, skill=skill, **kwargs)


def _register(
    id_: str,
    kwargs: dict[str, Any],
    entry_point: str = ENTRY_POINT,
    vector_entry_point: str = VECTOR_ENTRY_POINT,
) -> bool:
    existing = gym.registry.get(id_)
    if existing is not None:
        if (
            existing.entry_point == entry_point
            and existing.kwargs == kwargs
            and existing.vector_entry_point == vector_entry_point
        ):
            return False
        if existing.entry_point not in _OURS:
            warnings.warn(
                f"gymnasium id {id_} is already registered by {existing.entry_point}; "
                "MimicAgent leaves it alone",
                stacklevel=3,
            )
            return False
        del gym.registry[id_]
    gym.register(
        id=id_, entry_point=entry_point, vector_entry_point=vector_entry_point, kwargs=kwargs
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
        entries = list_references()
    except Exception as exc:  # an unreadable user folder must not break `import mimic_envs`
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
        if not CAMEL_CASE.match(e.skill):  # a stray file (a backup copy): no id can name it
            continue  # (mimic list reports it)
        try:
            new += _register_entry(e)
        except Exception as exc:  # one entry must not stop the others (or the import)
            warnings.warn(f"could not register {e.env_id} ({exc})", stacklevel=2)
    return new


def _register_entry(e: ReferenceInfo) -> list[str]:
    """The ids of one listed reference: usable ones, or :func:`unreadable_env` ones when its
    file could not be read."""
    mimic, eureka = e.env_id, eureka_env_id(e.robot, e.skill)
    has_reward = (
        e.source == "builtin"
        or find(e.robot, e.skill, source="builtin") is not None
        or eureka_reward_path(e.robot, e.skill).is_file()
    )
    kwargs: dict[str, Any] = {"robot": e.robot, "skill": e.skill}
    if e.error is not None:
        pairs = [(mimic, kwargs)] + ([(eureka, {**kwargs, "eureka": True})] if has_reward else [])
        return [
            id_
            for id_, kw in pairs
            if _register(id_, kw, UNREADABLE_ENTRY_POINT, UNREADABLE_VECTOR_ENTRY_POINT)
        ]
    new = [mimic] if _register(mimic, kwargs) else []
    if has_reward and _register(eureka, kwargs, EUREKA_ENTRY_POINT, EUREKA_VECTOR_ENTRY_POINT):
        new.append(eureka)
    return new


def sync_reference_ids(robot: str, skill: str) -> list[str]:
    """Bring the ids of one reference up to date after it was saved or removed (what
    :func:`mimic_envs.references.save` and ``remove`` call).

    Does nothing unless :func:`register_envs` ran in this process (``import mimic_envs``). A
    registered reference (user or built-in) gets its ``Mimic`` id, and its ``Eureka`` id when
    it is built in or has a registered reward program; one no longer registered loses both.

    Returns:
        The ids registered or unregistered by this call.
    """
    if not any(env_id(r, CUSTOM_SKILL) in gym.registry for r in ROBOT_NAMES):
        return []
    mimic, eureka = env_id(robot, skill), eureka_env_id(robot, skill)
    path = find(robot, skill)
    if path is None:
        gone = [
            i for i in (mimic, eureka) if getattr(gym.registry.get(i), "entry_point", None) in _OURS
        ]
        for id_ in gone:
            del gym.registry[id_]
        return gone
    kwargs = {"robot": robot, "skill": skill}
    new = [mimic] if _register(mimic, kwargs) else []
    builtin = find(robot, skill, source="builtin") is not None
    if (builtin or eureka_reward_path(robot, skill).is_file()) and _register(
        eureka, kwargs, EUREKA_ENTRY_POINT, EUREKA_VECTOR_ENTRY_POINT
    ):
        new.append(eureka)
    return new


def registered_ids(include_custom: bool = False) -> list[str]:
    """Sorted ids currently registered for MimicAgent's imitation env (no Eureka ids)."""
    ids = [k for k, s in gym.registry.items() if s.entry_point == ENTRY_POINT]
    if not include_custom:
        ids = [k for k in ids if not k.endswith(f"-{CUSTOM_SKILL}-v0")]
    return sorted(ids)


def registered_eureka_ids() -> list[str]:
    """Sorted ``Eureka{Robot}-{Skill}-v0`` ids currently registered."""
    return sorted(k for k, s in gym.registry.items() if s.entry_point == EUREKA_ENTRY_POINT)


def warn_id_mismatch(spec: EnvSpec | None) -> None:
    """Warn when an env made from ``spec`` got ``robot=`` / ``skill=`` arguments that name
    another env than its id (``gym.make("MimicGo2-Trot-v0", robot="go2w")``); a ``Custom``
    id takes any skill but not another robot. The envs call it when ``gym.make`` /
    ``gym.make_vec`` set their spec."""
    registered = gym.registry.get(spec.id) if spec is not None else None
    if registered is None or "robot" not in registered.kwargs:
        return
    robot, skill = registered.kwargs["robot"], registered.kwargs.get("skill", CUSTOM_SKILL)
    passed = {k: spec.kwargs[k] for k in ("robot", "skill") if k in spec.kwargs}
    try:
        given_robot = normalize_name(passed.get("robot", robot))
    except ValueError:  # the env could not have been made
        return
    given_skill = passed.get("skill", skill) if skill != CUSTOM_SKILL else skill
    if (given_robot, given_skill) == (robot, skill) or not isinstance(given_skill, str):
        return
    tracked = (eureka_env_id if spec.id.startswith("Eureka") else env_id)(given_robot, given_skill)
    differ = {"robot": given_robot != robot, "skill": given_skill != skill}
    args = ", ".join(f"{k}={v!r}" for k, v in passed.items() if differ[k])
    warnings.warn(
        f"{spec.id} was made with {args}: the env is {tracked} though its id says {spec.id}; "
        f"make {tracked} instead to keep run names honest",
        UserWarning,
        stacklevel=4,
    )
