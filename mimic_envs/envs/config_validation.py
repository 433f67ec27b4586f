"""The value checks of an env config: ranges, choices and signs no env can run without."""

from __future__ import annotations

import dataclasses
import math
import numbers
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from mimic_envs.envs.config import MimicEnvConfig, RewardConfig


def validate(cfg: MimicEnvConfig) -> None:
    """Refuse values no env can run with (``ValueError`` naming the ``group__field`` key);
    called by every :class:`~mimic_envs.envs.config.MimicEnvConfig` when it is built."""

    def fail(key: str, msg: str) -> None:
        raise ValueError(f"config {key} {msg}")

    _validate_finite(cfg)
    if cfg.sim.frame_skip < 1:
        fail("sim__frame_skip", f"must be >= 1, got {cfg.sim.frame_skip}")
    if cfg.sim.timestep is not None and cfg.sim.timestep <= 0:
        fail("sim__timestep", f"must be positive, got {cfg.sim.timestep}")
    if cfg.observation.history_length < 0:
        fail("observation__history_length", f"must be >= 0, got {cfg.observation.history_length}")
    if any(d < 1 for d in cfg.observation.lookahead_steps):
        fail(
            "observation__lookahead_steps",
            f"must be positive, got {cfg.observation.lookahead_steps}",
        )
    if cfg.observation.mode not in ("teacher", "student", "dict"):
        fail(
            "observation__mode",
            f"must be 'teacher', 'student' or 'dict', got {cfg.observation.mode!r}",
        )
    if cfg.reference.init_phase not in ("random", "zero"):
        fail(
            "reference__init_phase", f"must be 'random' or 'zero', got {cfg.reference.init_phase!r}"
        )
    if cfg.termination.episode_length_s <= 0:
        fail("termination__episode_length_s", "must be positive")
    for f in dataclasses.fields(cfg.randomization):
        value = getattr(cfg.randomization, f.name)
        if f.name.endswith(("_range", "_interval_s")) and value is not None and value[0] > value[1]:
            fail(f"randomization__{f.name}", f"must be (low, high) with low <= high, got {value}")
    for f in dataclasses.fields(cfg.reward):
        if f.name.endswith("_scale") and getattr(cfg.reward, f.name) < 0:
            fail(
                f"reward__{f.name}",
                f"must be >= 0 (a kernel exp(-k e)), got {getattr(cfg.reward, f.name)}",
            )
    _validate_weight_signs(cfg.reward)
    for name in ("soft_joint_pos_limit", "soft_joint_vel_limit", "soft_torque_limit"):
        v = getattr(cfg.reward, name)
        if not 0 < v <= 1:
            fail(f"reward__{name}", f"must be in (0, 1], got {v}")


def _validate_finite(cfg: MimicEnvConfig) -> None:
    """Refuse NaN and infinity in every float field (and each float of a tuple field): the
    range and sign checks below let NaN through, and the env would compute NaN rewards."""
    for group in dataclasses.fields(cfg):
        section = getattr(cfg, group.name)
        if not dataclasses.is_dataclass(section):
            continue
        for f in dataclasses.fields(section):
            value = getattr(section, f.name)
            if any(not math.isfinite(v) for v in _floats(value)):
                raise ValueError(
                    f"config {group.name}__{f.name} must be a finite number, got {value!r}"
                )


def _floats(value: Any) -> list[float]:
    """The floats of a field value (numpy's too): itself, or the items of a tuple or list."""
    items = value if isinstance(value, tuple | list) else (value,)
    return [
        float(v)
        for v in items
        if isinstance(v, numbers.Real) and not isinstance(v, numbers.Integral)
    ]


def _validate_weight_signs(reward: RewardConfig) -> None:
    """Imitation weights >= 0, cost weights <= 0: the term tables report ``reward_*`` terms
    as bonuses and ``cost_*`` terms as penalties (``info["reward_terms"]``, the evaluation)."""
    from mimic_envs.envs.rewards import TERMS  # rewards imports this module

    for t in TERMS:
        w = getattr(reward, t.weight_field)
        bonus = t.kind == "reward"
        if w < 0 if bonus else w > 0:
            rule, role, wrong = (
                (">= 0", "an imitation bonus", "negative")
                if bonus
                else ("<= 0", "a cost", "positive")
            )
            raise ValueError(
                f"config reward__{t.weight_field} must be {rule} ({t.name} is {role}; a {wrong} "
                f"weight turns it into its opposite), got {w}"
            )
