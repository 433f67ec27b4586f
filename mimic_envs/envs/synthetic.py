"""Procedural references for tests, benchmarks and smoke checks (not skills of the library).

:func:`trot_reference` is a cyclic diagonal trot travelling forward (optionally turning);
:func:`crouch_reference` a non-cyclic crouch and stand. Both are kinematically consistent:
joint angles come from the analytic leg IK of the robot spec, end-effector points from FK,
stance feet stay on the ground, and contacts come from the foot height.
"""

from __future__ import annotations

import numpy as np

from mimic_envs.ground import rotations
from mimic_envs.references import Reference
from mimic_envs.robots import load as load_robot
from mimic_envs.robots.kinematics import leg_fk, leg_ik

CONTACT_TOLERANCE = 0.005
"""An end effector within this height above its touching height counts as in contact, m."""


def _assemble(
    robot: str,
    skill: str,
    base_pos: np.ndarray,
    base_rpy: np.ndarray,
    feet_world: np.ndarray,
    duration: float,
    cyclic: bool,
    wheel_vel: np.ndarray | None = None,
) -> Reference:
    spec = load_robot(robot)
    quat = rotations.quat_from_euler(base_rpy)
    feet_base = rotations.quat_rotate_inverse(quat[:, None, :], feet_world - base_pos[:, None, :])
    ik = leg_ik(spec, feet_base)
    joint_pos = np.clip(ik.joint_pos, spec.joint_lower, spec.joint_upper)
    foot_pos = base_pos[:, None, :] + rotations.quat_rotate(
        quat[:, None, :], leg_fk(spec, joint_pos)
    )
    contacts = foot_pos[..., 2] < spec.end_effector_radius + CONTACT_TOLERANCE
    n = len(base_pos)
    return Reference(
        base_pos=base_pos,
        base_quat=quat,
        joint_pos=joint_pos,
        wheel_vel=np.zeros((n, spec.num_wheels)) if wheel_vel is None else wheel_vel,
        foot_pos=foot_pos,
        contacts=contacts,
        meta={
            "robot": spec.name,
            "skill": skill,
            "duration_s": float(duration),
            "cyclic": cyclic,
            "aerial": False,
            "generator": "mimic_envs.envs.synthetic",
        },
    )


def trot_reference(
    robot: str = "go2",
    *,
    speed: float = 0.3,
    yaw_rate: float = 0.0,
    duration: float = 0.5,
    frames: int = 25,
    swing_height: float = 0.06,
    skill: str = "SynthTrot",
) -> Reference:
    """A cyclic trot: diagonal pairs (FL+RR, FR+RL) swing in turn, duty factor 0.5.

    Args:
        robot: ``"go2"`` or ``"go2w"``.
        speed: forward speed of the base, m/s.
        yaw_rate: turning rate, rad/s (the root offset per cycle then includes a yaw).
        duration: one gait cycle, s.
        frames: keyframe intervals per cycle (``frames + 1`` keyframes are stored).
        swing_height: peak end-effector lift during swing, m.
        skill: the reference's skill name.
    """
    spec = load_robot(robot)
    t = np.linspace(0.0, duration, frames + 1)
    phi = t / duration
    nominal = leg_fk(spec, spec.default_pose)  # (4, 3) base frame
    height = spec.standing_height
    yaw = yaw_rate * t
    # base path: integrate the body-frame forward speed along the heading
    if abs(yaw_rate) > 1e-9:
        x = speed / yaw_rate * np.sin(yaw)
        y = speed / yaw_rate * (1.0 - np.cos(yaw))
    else:
        x, y = speed * t, np.zeros_like(t)
    base_pos = np.stack([x, y, np.full_like(t, height)], axis=1)
    rpy = np.stack([np.zeros_like(t), np.zeros_like(t), yaw], axis=1)
    stride = speed * duration
    offsets = np.array([0.0, 0.5, 0.5, 0.0])  # FL, FR, RL, RR
    feet_base = np.empty((len(t), 4, 3))
    for leg in range(4):
        s = (phi + offsets[leg]) % 1.0  # 0..0.5 stance, 0.5..1 swing
        stance = s < 0.5
        u = np.where(stance, s / 0.5, (s - 0.5) / 0.5)
        dx = np.where(stance, stride * (0.5 - u), stride * (u - 0.5))
        dz = np.where(stance, 0.0, swing_height * np.sin(np.pi * u))
        feet_base[:, leg] = nominal[leg] + np.stack([dx, np.zeros_like(dx), dz], axis=1)
    quat = rotations.quat_from_euler(rpy)
    feet_world = base_pos[:, None, :] + rotations.quat_rotate(quat[:, None, :], feet_base)
    return _assemble(robot, skill, base_pos, rpy, feet_world, duration, cyclic=True)


def crouch_reference(
    robot: str = "go2",
    *,
    depth: float = 0.06,
    duration: float = 1.0,
    frames: int = 50,
    skill: str = "SynthCrouch",
) -> Reference:
    """A non-cyclic crouch: the base sinks by ``depth`` and pitches slightly, then stands up."""
    spec = load_robot(robot)
    t = np.linspace(0.0, duration, frames + 1)
    s = 0.5 * (1.0 - np.cos(2 * np.pi * t / duration))  # 0 -> 1 -> 0
    nominal = leg_fk(spec, spec.default_pose)
    base_pos = np.stack(
        [np.zeros_like(t), np.zeros_like(t), spec.standing_height - depth * s], axis=1
    )
    rpy = np.stack([np.zeros_like(t), 0.1 * s, np.zeros_like(t)], axis=1)
    feet_world = np.broadcast_to(
        nominal + np.array([0.0, 0.0, spec.standing_height]), (len(t), 4, 3)
    )
    return _assemble(robot, skill, base_pos, rpy, np.array(feet_world), duration, cyclic=False)
