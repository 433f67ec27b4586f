"""The hand-written reward programs of the built-in skills (Eureka's "human reward").

One file per skill in ``reference_gen/eureka/rewards/``, named ``<robot>_<skill_snake>.py``
like the trajectory programs in ``reference_gen/library/skills/``, each a reward program in the
contract of :mod:`reference_gen.eureka.reward_program`. Eureka's paper compares its searched
rewards against the reward a person wrote for the task; these are ours, written from each
skill's description and trajectory program. Each one gives a kinematic replay of its skill's
reference more total reward than standing still (tested).
"""

from __future__ import annotations

import re
from importlib import resources
from importlib.resources.abc import Traversable

from mimic_envs.robots import normalize_name

__all__ = ["human_reward", "human_reward_skills"]


def _file_name(robot: str, skill: str) -> str:
    snake = re.sub(r"(?<!^)(?=[A-Z])", "_", skill).lower()
    return f"{normalize_name(robot)}_{snake}.py"


def _folder() -> Traversable:
    return resources.files("reference_gen.eureka") / "rewards"


def human_reward_skills(robot: str) -> list[str]:
    """The skills of ``robot`` that ship a hand-written reward, as CamelCase names."""
    prefix = f"{normalize_name(robot)}_"
    names = sorted(p.name for p in _folder().iterdir() if p.name.endswith(".py"))
    return [
        "".join(part.capitalize() for part in n[len(prefix) : -3].split("_"))
        for n in names
        if n.startswith(prefix)
    ]


def human_reward(robot: str, skill: str) -> str:
    """The source of the hand-written reward program of a built-in skill.

    Raises:
        ValueError: unknown robot, or no hand-written reward for that skill (the message lists
            the skills that have one).
    """
    path = _folder() / _file_name(robot, skill)
    if not path.is_file():
        known = ", ".join(human_reward_skills(robot))
        raise ValueError(
            f"no hand-written reward program for {skill!r} on {robot}; built-in ones: {known}"
        )
    return path.read_text(encoding="utf-8")
