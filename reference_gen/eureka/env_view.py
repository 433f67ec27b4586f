"""The step view of the simulated robots: :class:`StepView` fields from the env core's state.

The ``Eureka…`` envs hand their reward program the same documented fields
(:data:`~reference_gen.eureka.step_view.FIELDS`) as the rollouts and replays of
:mod:`reference_gen.eureka.replay`, built here from the core's
:class:`~mimic_envs.envs.batch_state.BatchState` after each control step:

=================== ===========================================================================
field               from the simulation
=================== ===========================================================================
base_pos / _quat    the free joint's position and orientation
base_lin_vel        world linear velocity (MuJoCo's free-joint qvel)
base_ang_vel        world angular velocity (the body-frame qvel rotated)
base_lin_vel_b      ``R^T`` base_lin_vel
base_ang_vel_b      the free joint's body-frame angular velocity
projected_gravity   ``R^T (0, 0, -1)``
joint_pos / _vel    the 12 leg joints; ``wheel_vel`` the Go2-W's 4 wheel joints
joint_torque        the 12 leg actuators' forces of the last physics substep
ee_pos / ee_pos_b   leg forward kinematics of the end-effector points (world / body)
contacts            end-effector geoms touching the floor
action / prev_action the clipped action of this step and of the step before
time / phase        control steps since the reset x dt; the skill clock of the reference row
=================== ===========================================================================

A robot whose state diverged (NaN or huge velocities) gets zeros instead of its non-finite
values, so that the program's output stays finite; the env zeroes that robot's reward anyway.
"""

from __future__ import annotations

import numpy as np

from mimic_envs.envs.batch_state import BatchState
from mimic_envs.robots import RobotSpec
from reference_gen.eureka.step_view import FIELDS, StepView

__all__ = ["StepViewBuilder"]


class StepViewBuilder:
    """Builds the step-view field arrays of N robots from a :class:`BatchState`.

    Args:
        spec: the robot.
        num_envs: N.
    """

    def __init__(self, spec: RobotSpec, num_envs: int) -> None:
        self.num_wheels = spec.num_wheels
        default = np.broadcast_to(np.asarray(spec.default_pose, dtype=float), (num_envs, 12))
        self._default = np.array(default)
        self._default.setflags(write=False)

    def arrays(
        self, s: BatchState, time: np.ndarray, phase: np.ndarray, diverged: np.ndarray
    ) -> dict[str, np.ndarray]:
        """Every field of :data:`FIELDS` as an (N, ...) array (fresh copies, finite)."""
        rot = s.root_rot
        lin = s.root_lin_vel
        out = {
            "base_pos": s.root_pos,
            "base_quat": s.root_quat,
            "base_lin_vel": lin,
            "base_ang_vel": s.root_ang_vel,
            "base_lin_vel_b": np.matmul(lin[:, None, :], rot)[:, 0],
            "base_ang_vel_b": s.root_ang_vel_body,
            "projected_gravity": -rot[:, 2, :],
            "joint_pos": s.joint_pos,
            "joint_vel": s.joint_vel[:, :12],
            "joint_torque": s.actuator_force[:, :12],
            "default_joint_pos": self._default,
            "wheel_vel": s.joint_vel[:, 12 : 12 + self.num_wheels],
            "ee_pos": s.root_pos[:, None, :] + s.ee_rel,
            "ee_pos_b": s.link_pos_body[:, 8:],
            "contacts": np.asarray(s.contacts) > 0.5,
            "action": s.action,
            "prev_action": s.last_action,
            "time": time,
            "phase": phase,
        }
        out = {k: np.array(v) for k, v in out.items()}  # the state's arrays are views
        if diverged.any():
            for v in out.values():
                if v.dtype != bool:
                    v[diverged] = np.nan_to_num(v[diverged], nan=0.0, posinf=0.0, neginf=0.0)
        return out

    @staticmethod
    def view(arrays: dict[str, np.ndarray], dt: float) -> StepView:
        """A checked, read-only :class:`StepView` of ``arrays``."""
        return StepView(**{f.name: arrays[f.name] for f in FIELDS}, dt=dt)
