"""One evaluation episode recorded step by step: what the tracking, gait and robustness
figures of :mod:`mimic_envs.evaluation` are computed from."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from mimic_envs.ground import rotations


@dataclass
class EpisodeTrace:
    """Per-step record of one evaluation episode."""

    rewards: list[float] = field(default_factory=list)
    imitation: list[float] = field(default_factory=list)
    errors: list[dict[str, float]] = field(default_factory=list)
    squared: list[np.ndarray] = field(default_factory=list)
    """Per step: the six squared errors of :func:`squared_tracking_errors` (diverged steps
    left out)."""
    start_pos: np.ndarray | None = None
    """The base position after the reset, before the first step."""
    base_pos: list[np.ndarray] = field(default_factory=list)
    base_lin_vel: list[np.ndarray] = field(default_factory=list)
    joint_pos: list[np.ndarray] = field(default_factory=list)
    contacts: list[np.ndarray] = field(default_factory=list)
    reason: str | None = None
    nan_actions: int = 0
    """Steps whose action had a NaN entry (the env ran it as 0, ``info["action_nan"]``)."""

    @property
    def length(self) -> int:
        return len(self.rewards)


class ContactReader:
    """End-effector ground contacts (4,) from a MuJoCo ``data`` (feet or wheels vs the floor)."""

    def __init__(self, model: mujoco.MjModel, geom_names: tuple[str, ...]) -> None:
        self._floor = model.geom("floor").id
        self._slot = {model.geom(g).id: i for i, g in enumerate(geom_names)}

    def __call__(self, data: mujoco.MjData) -> np.ndarray:
        flags = np.zeros(len(self._slot), dtype=bool)
        for c in data.contact[: data.ncon]:
            other = c.geom2 if c.geom1 == self._floor else c.geom1 if c.geom2 == self._floor else -1
            slot = self._slot.get(int(other))
            if slot is not None:
                flags[slot] = True
        return flags


def squared_tracking_errors(env: gym.Env) -> np.ndarray:
    """The six squared tracking errors of the current step (``evaluation.TRACKING_KEYS``).

    ``||dp||^2``, ``theta^2``, mean over the leg joints of ``dq^2``, mean over the leg joints
    and wheels of ``d(dq)^2``, ``||dv||^2``, ``||dw||^2``: the simulated state of ``env`` (a
    Mimic env, after ``step``) against the reference row the step was scored on
    (``env.unwrapped.reference_target()``). Their means over steps are the E_* figures.
    """
    u = env.unwrapped
    spec, d = u.robot_spec, u.data
    ref = u.reference_target()
    dofs = np.concatenate([spec.leg_dof_adr, spec.wheel_dof_adr]).astype(np.intp)
    quat = d.qpos[3:7]
    ang_vel_world = rotations.quat_rotate(quat, d.qvel[3:6])  # free joint: body frame
    theta = float(rotations.quat_angle(quat, ref["base_quat"]))
    return np.array(
        [
            np.sum(np.square(d.qpos[:3] - ref["base_pos"])),
            theta * theta,
            np.mean(np.square(d.qpos[spec.leg_qpos_adr] - ref["joint_pos"])),
            np.mean(np.square(d.qvel[dofs] - ref["joint_vel"])),
            np.sum(np.square(d.qvel[:3] - ref["base_lin_vel"])),
            np.sum(np.square(ang_vel_world - ref["base_ang_vel"])),
        ]
    )


def run_episode(
    env: gym.Env,
    policy: Any,
    seed: int,
    on_step: Callable[[gym.Env], Any] | None = None,
    phase: float = 0.0,
) -> EpisodeTrace:
    """Roll out ``policy`` for one episode from ``phase``, recording what the metrics need.

    ``on_step`` is called with ``env`` after each step (e.g. to record the states of a video,
    :func:`mimic_envs.video.rollout_state`).
    """
    u = env.unwrapped
    spec = u.robot_spec
    contacts = ContactReader(u.model, spec.contact_geoms)
    trace = EpisodeTrace()
    obs, _ = env.reset(seed=seed, options={"phase": phase})
    trace.start_pos = u.data.qpos[:3].copy()
    while True:
        obs, reward, terminated, truncated, info = env.step(policy.act(obs))
        d = u.data
        trace.rewards.append(float(reward))
        terms = info.get("reward_terms", {})
        trace.imitation.append(float(sum(v for k, v in terms.items() if k.startswith("reward_"))))
        trace.errors.append(dict(info.get("tracking_errors", {})))
        trace.nan_actions += bool(info.get("action_nan", False))
        if not info.get("diverged", False):
            trace.squared.append(squared_tracking_errors(env))
        trace.base_pos.append(d.qpos[:3].copy())
        trace.base_lin_vel.append(d.qvel[:3].copy())
        trace.joint_pos.append(d.qpos[spec.leg_qpos_adr].copy())
        trace.contacts.append(contacts(d))
        if on_step is not None:
            on_step(env)
        if terminated or truncated:
            trace.reason = info.get("termination_reason")
            return trace
