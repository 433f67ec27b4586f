"""`ActionMapper`: policy actions in [-1, 1] -> PD position targets (legs), wheel velocities.

Legs: ``q* = q_default + s * a`` (or ``q_ref + s_res * a`` with reference feed-forward),
clipped to the joint range; the MJCF position actuators then apply
``tau = kp (q* - q) - kd dq`` every physics step, clipped to the motor torque limits
(``forcerange``). Wheels: ``w* = s_w * a`` (or ``w_ref + s_w * a``), clipped to the wheel
velocity limit; the velocity actuators apply ``tau = kv (w* - w)``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mimic_envs.envs.config import ControlConfig
from mimic_envs.robots import RobotSpec


def _per_joint(value: float | tuple[float, ...], key: str, num_joints: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        return np.full(num_joints, float(arr))
    if arr.shape != (num_joints,):
        raise ValueError(
            f"config {key} must be one number or {num_joints} (one per leg joint), got {arr.size}"
        )
    return arr.copy()


class ActionMapper:
    """Maps actions to actuator targets for one robot and control config.

    Args:
        spec: the robot (joint ranges, default pose, wheel limits).
        cfg: the control config.
        goal_step: the reference row ahead of the current one that feed-forward uses.
    """

    def __init__(self, spec: RobotSpec, cfg: ControlConfig, goal_step: int = 1) -> None:
        nw, nj = spec.num_wheels, spec.num_joints
        lower, upper, q0 = spec.joint_lower, spec.joint_upper, spec.default_pose
        if cfg.reference_feedforward:
            leg = _per_joint(cfg.residual_action_scale, "control__residual_action_scale", nj)
        elif cfg.action_scale is None:
            leg = np.maximum(upper - q0, q0 - lower)  # reach the farther limit at |a| = 1
        else:
            leg = _per_joint(cfg.action_scale, "control__action_scale", nj)
        limit = spec.wheel_velocity_limit
        wheel = limit if cfg.wheel_action_scale is None else cfg.wheel_action_scale
        self.num_actions = nj + nw
        self.leg_action_scale = leg.copy()
        """Leg target offset per unit action, rad (12,)."""
        self.wheel_action_scale = float(wheel) if nw else 0.0
        """Wheel velocity target per unit action, rad/s."""
        self._scale = np.concatenate([leg, np.full(nw, wheel)])
        self._offset = np.concatenate([q0, np.zeros(nw)])
        self.low = np.concatenate([lower, np.full(nw, -limit)])
        self.high = np.concatenate([upper, np.full(nw, limit)])
        self._leg_ff = cfg.reference_feedforward
        self._wheel_ff = cfg.wheel_feedforward and nw > 0
        self._goal_step = goal_step
        self._name = spec.env_name
        self._nj, self._nw = nj, nw

    def process(self, actions: Any, num_envs: int) -> tuple[np.ndarray, np.ndarray]:
        """Validate a batch of actions: NaN entries -> 0 (reported per robot), all clipped.

        Args:
            actions: (N, na) actions, one row per robot.
            num_envs: N.

        Returns:
            The actions to apply ((N, na) float64, a new array) and a (N,) NaN mask.

        Raises:
            ValueError: the actions have the wrong shape.
        """
        a = np.array(actions, dtype=np.float64)  # a copy: clipped in place below
        n = self.num_actions
        if a.shape != (num_envs, n):  # no reshaping: (n, N) or (N * n,) would mix up robots
            raise ValueError(
                f"actions must have shape ({num_envs}, {n}) for {num_envs} {self._name} "
                f"robot(s) ({self.describe_actions()}), got {a.shape}"
            )
        bad = np.isnan(a)
        if bad.any():
            nan = bad.any(axis=1)
            a[bad] = 0.0
        else:
            nan = np.zeros(num_envs, dtype=bool)
        np.maximum(a, -1.0, out=a)  # = np.clip (no NaN left), cheaper
        np.minimum(a, 1.0, out=a)
        return a, nan

    def describe_actions(self) -> str:
        """What the action entries drive, e.g. "12 leg joints + 4 wheels"."""
        return f"{self._nj} leg joints" + (f" + {self._nw} wheels" if self._nw else "")

    @property
    def needs_reference(self) -> bool:
        """Whether :meth:`targets` reads the reference (feed-forward of legs or wheels)."""
        return self._leg_ff or self._wheel_ff

    def targets(
        self,
        a: np.ndarray,
        ref_joint_pos: np.ndarray | None = None,
        ref_wheel_vel: np.ndarray | None = None,
    ) -> np.ndarray:
        """Clipped actuator targets (N, nu) of actions ``a`` (N, na); ``ref_*`` are the
        reference one goal step ahead, needed with feed-forward (:attr:`needs_reference`)."""
        t = self._scale * a
        nj = self._nj
        if self._leg_ff:
            t[:, :nj] += ref_joint_pos
            if self._wheel_ff:
                t[:, nj:] += ref_wheel_vel
        elif self._wheel_ff:
            t[:, :nj] += self._offset[:nj]
            t[:, nj:] += ref_wheel_vel
        else:
            t += self._offset  # zero for the wheels
        np.maximum(t, self.low, out=t)
        return np.minimum(t, self.high, out=t)
