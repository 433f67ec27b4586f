"""Construction-time checks: the fused step computes what the tables and the core declare.

:mod:`.fused_step` evaluates a reward term by its declared shape, not by its function, and
fills the state with bulk calls of its own, not with ``MimicCore.state``. An edit to one side
that the other lacks would change the reward on some backends and not on others, silently.
These checks compute both sides once on a random state and raise ``ValueError`` naming the
term or field that disagrees and what to update.

Each check runs once per process per key: the code it compares (the term tables, the fill
and the core's state function), the robot and the flat layout. Making many envs of one robot
costs them once: both took 1.8 ms at N = 1 on the shared 2-core development machine, and a
passed key is looked up in 7 us.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mimic_envs.envs import rewards
from mimic_envs.envs.batch_state import BatchState, random_state

_ROWS = 4
"""Robots of the random state the reward check evaluates."""
_TOL = {"rtol": 1e-9, "atol": 1e-9}
_passed: set[tuple[Any, ...]] = set()
"""Keys of the checks that passed in this process."""


def _context_key(ctx: rewards.RewardContext) -> tuple[Any, ...]:
    values = (ctx.dt, ctx.joint_mid, ctx.joint_soft_half, ctx.soft_vel_limit,
              ctx.soft_torque_limit)  # fmt: skip
    return tuple(np.asarray(v, dtype=float).tobytes() for v in values)


def check_shapes(fused: Any, flat: Any, ctx: rewards.RewardContext) -> None:
    """Raise ``ValueError`` unless every shaped term of :data:`rewards.TERMS` and every
    ``sqrt_of`` / ``mean_abs_of`` tracking error evaluates, fused, as its function does.

    Args:
        fused: the :class:`~.fused_step.FusedRewards` just built.
        flat: the :class:`~.fused_step.FlatState` it gathers from.
        ctx: the per-model constants it was built with.
    """
    key = ("shapes", rewards.TERMS, rewards.TRACKING, type(fused).raw, flat.layout_key,
           _context_key(ctx))  # fmt: skip
    if key in _passed:
        return
    s = random_state(flat.field_shapes, _ROWS, np.random.default_rng(0))
    raw, means = fused.raw(s, flat.array_of(s))
    named = {t.name: t.fn(s, ctx) for t in rewards.TERMS}
    for k, t in enumerate(rewards.TERMS):
        if t.shape is not None and not np.allclose(raw[:, k], named[t.name], **_TOL):
            _disagree(t.name, repr(t.shape))
    fused_errors = fused.errors(s, raw, means)
    for e in rewards.TRACKING:
        declared = f"sqrt_of={e.sqrt_of!r}" if e.sqrt_of else f"mean_abs_of={e.mean_abs_of!r}"
        if (e.sqrt_of or e.mean_abs_of) and not np.allclose(
            fused_errors[e.name], e.fn(s, named), **_TOL
        ):
            _disagree(e.name, declared)
    _passed.add(key)


def _disagree(name: str, shape: str) -> None:
    raise ValueError(
        f"{name}: its function and its declared shape {shape} disagree; update the shape or "
        "drop it (mimic_envs/envs/rewards.py)"
    )


def check_fill(core: Any, flat: Any) -> None:
    """Raise ``ValueError`` unless ``flat.fill`` computes every :class:`BatchState` field as
    ``core.state`` does, on a random state of the core's robots.

    The core's physics state, sensors and episode arrays are scrambled for the comparison and
    restored afterwards (every velocity and reference row then differs from the rest state a
    new core is in, where a field that fill forgets to write can still be right).

    Args:
        core: the :class:`~.core.MimicCore` being built (numpy backend).
        flat: its :class:`~.fused_step.FlatState` over every robot.
    """
    key = ("fill", type(core).state, type(flat).fill, core.spec.name, core.track.cyclic,
           flat.layout_key)  # fmt: skip
    if key in _passed:
        return
    rng = np.random.default_rng(0)
    b = core.backend
    arrays = [b.state, b.sensordata, core.index, core.cycle, core.last_action,
              core.prev_leg_vel, core.dr_params]  # fmt: skip
    saved = [x.copy() for x in arrays]
    try:
        action = _scramble(core, rng)
        fused, plain = flat.fill(action), core.state(slice(None), action)
        wrong = _first_difference(fused, plain)
    finally:
        for x, copy in zip(arrays, saved, strict=True):
            x[...] = copy
    if wrong is not None:
        raise ValueError(
            f"FlatState.fill computes BatchState.{wrong} differently from MimicCore.state: "
            "write it in FlatState.fill as MimicCore.state computes it "
            "(mimic_envs/envs/fused_step.py)"
        )
    _passed.add(key)


def _scramble(core: Any, rng: np.random.Generator) -> np.ndarray:
    """Random physics state, sensors and episode arrays in ``core``; returns an action."""
    b, tr = core.backend, core.track
    b.time[:] = rng.uniform(0.0, 10.0, b.time.shape)
    b.qpos[:] = rng.normal(size=b.qpos.shape)
    b.qpos[:, 3:7] /= np.linalg.norm(b.qpos[:, 3:7], axis=1, keepdims=True)
    b.qvel[:] = 3.0 * rng.normal(size=b.qvel.shape)
    b.sensordata[:] = rng.uniform(-1.0, 2.0, b.sensordata.shape)
    core.index[:] = rng.integers(0, tr.num_steps + 1, core.index.shape)
    core.cycle[:] = rng.integers(0, 2, core.cycle.shape) if tr.cyclic else 0
    for x in (core.last_action, core.prev_leg_vel, core.dr_params):
        x[:] = rng.normal(size=x.shape)
    return rng.uniform(-1.0, 1.0, core.last_action.shape)


def _first_difference(fused: BatchState, plain: BatchState) -> str | None:
    """The first field (in :class:`BatchState` order) where the two states differ, or None."""
    for name in fused.__dataclass_fields__:
        if name != "xp" and not np.allclose(getattr(fused, name), getattr(plain, name), **_TOL):
            return name
    return None
