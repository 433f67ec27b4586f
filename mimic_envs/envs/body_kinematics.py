"""Vectorized base-frame kinematics of N robots: rotation matrices and leg points.

The leg points follow the analytic leg chain of :mod:`mimic_envs.robots.kinematics` (exact
for the MJCF models: the tests compare them with MuJoCo's own ``xpos`` / ``site_xpos`` and the
end effectors with :func:`~mimic_envs.robots.kinematics.leg_fk`), so the env needs no
``mj_kinematics`` call per robot after the physics step. Both functions are written as a few
whole-array operations: at small N their cost is the number of numpy calls, not the data.
"""

from __future__ import annotations

import numpy as np

from mimic_envs.robots import LEGS, RobotSpec

NUM_LINK_POINTS = 3 * len(LEGS)
"""Rows of :func:`leg_points`: 4 thighs, 4 calves, 4 end effectors."""
EE_ROWS = slice(2 * len(LEGS), 3 * len(LEGS))
"""The end-effector rows of :func:`leg_points`."""


def _quat_products_to_matrix() -> tuple[np.ndarray, np.ndarray]:
    # R = I + P C: P = the 16 products q_a q_b of (w, x, y, z), C their weights in each of the
    # 9 entries (the standard formula, e.g. R_00 = 1 - 2 (y y + z z)); every weight is +-2, so
    # the sums round exactly as the textbook expressions do
    c = np.zeros((4, 4, 3, 3))
    w, x, y, z = range(4)
    for (i, j), terms in {
        (0, 0): ((y, y, -2), (z, z, -2)), (0, 1): ((x, y, 2), (w, z, -2)),
        (0, 2): ((x, z, 2), (w, y, 2)), (1, 0): ((x, y, 2), (w, z, 2)),
        (1, 1): ((x, x, -2), (z, z, -2)), (1, 2): ((y, z, 2), (w, x, -2)),
        (2, 0): ((x, z, 2), (w, y, -2)), (2, 1): ((y, z, 2), (w, x, 2)),
        (2, 2): ((x, x, -2), (y, y, -2)),
    }.items():  # fmt: skip
        for a, b, weight in terms:
            c[a, b, i, j] = weight
    return c.reshape(16, 9), np.eye(3).reshape(9)


_Q2M, _EYE = _quat_products_to_matrix()


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3), body -> world, of unit quaternions (N, 4) (w, x, y, z)."""
    products = (q[:, :, None] * q[:, None, :]).reshape(len(q), 16)
    return (products @ _Q2M + _EYE).reshape(len(q), 3, 3)


def leg_points(spec: RobotSpec, joint_pos: np.ndarray) -> np.ndarray:
    """Thigh and calf body origins and end-effector points (N, 12, 3) in the base frame.

    Rows 0-3 thighs, 4-7 calves, 8-11 end effectors, each FL, FR, RL, RR.
    """
    n = len(joint_pos)
    q = joint_pos.reshape(n, len(LEGS), 3)
    cos, sin = np.cos(q), np.sin(q)
    ch, sh, ct, st = cos[..., 0], sin[..., 0], cos[..., 1], sin[..., 1]
    theta = q[..., 1] + q[..., 2]
    cth, sth = np.cos(theta), np.sin(theta)
    d, l1, l2, fx = spec.thigh_offsets_y, spec.thigh_length, spec.calf_length, spec.foot_offset_x
    hip = spec.hip_offsets
    out = np.empty((n, NUM_LINK_POINTS, 3))
    thigh, calf, ee = out[:, : len(LEGS)], out[:, len(LEGS) : EE_ROWS.start], out[:, EE_ROWS]
    thigh[..., 0] = hip[:, 0]
    d_ch, d_sh = d * ch, d * sh
    thigh[..., 1] = hip[:, 1] + d_ch
    thigh[..., 2] = hip[:, 2] + d_sh
    lz = -l1 * ct
    x_knee = -l1 * st
    calf[..., 0] = thigh[..., 0] + x_knee
    calf[..., 1] = thigh[..., 1] + -lz * sh
    calf[..., 2] = thigh[..., 2] + lz * ch
    # the end-effector point, as leg_fk computes it
    z = lz - fx * sth - l2 * cth
    ee[..., 0] = x_knee + fx * cth - l2 * sth + hip[:, 0]
    ee[..., 1] = d_ch - z * sh + hip[:, 1]
    ee[..., 2] = d_sh + z * ch + hip[:, 2]
    return out
