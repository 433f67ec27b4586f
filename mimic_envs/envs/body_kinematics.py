"""Vectorized base-frame kinematics of N robots: rotation matrices and leg points.

The leg points come from the analytic leg chain of :mod:`mimic_envs.robots.kinematics` (exact
for the MJCF models: the tests compare them with MuJoCo's own ``xpos`` / ``site_xpos``), so
the env needs no ``mj_kinematics`` call per robot after the physics step.
"""

from __future__ import annotations

import numpy as np

from mimic_envs.robots import RobotSpec
from mimic_envs.robots.kinematics import leg_fk


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3), body -> world, of unit quaternions (N, 4) (w, x, y, z)."""
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz, wx, wy, wz = x * y, x * z, y * z, w * x, w * y, w * z
    m = np.empty((len(q), 3, 3))
    m[:, 0, 0] = 1 - 2 * (yy + zz)
    m[:, 0, 1] = 2 * (xy - wz)
    m[:, 0, 2] = 2 * (xz + wy)
    m[:, 1, 0] = 2 * (xy + wz)
    m[:, 1, 1] = 1 - 2 * (xx + zz)
    m[:, 1, 2] = 2 * (yz - wx)
    m[:, 2, 0] = 2 * (xz - wy)
    m[:, 2, 1] = 2 * (yz + wx)
    m[:, 2, 2] = 1 - 2 * (xx + yy)
    return m


def leg_points(spec: RobotSpec, joint_pos: np.ndarray) -> np.ndarray:
    """Thigh and calf body origins and end-effector points (N, 12, 3) in the base frame.

    Rows 0-3 thighs, 4-7 calves, 8-11 end effectors, each FL, FR, RL, RR.
    """
    q = joint_pos.reshape(-1, 4, 3)
    qh, qt = q[..., 0], q[..., 1]
    ch, sh = np.cos(qh), np.sin(qh)
    d, l1 = spec.thigh_offsets_y, spec.thigh_length
    hip = spec.hip_offsets
    thigh = hip + np.stack([np.zeros_like(qh), d * ch, d * sh], axis=-1)
    lz = -l1 * np.cos(qt)
    calf = thigh + np.stack([-l1 * np.sin(qt), -lz * sh, lz * ch], axis=-1)
    return np.concatenate([thigh, calf, leg_fk(spec, joint_pos)], axis=1)
