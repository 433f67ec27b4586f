"""Vectorized base-frame kinematics of N robots: rotation matrices and leg points.

The leg points follow the analytic leg chain of :mod:`mimic_envs.robots.kinematics` (exact
for the MJCF models: the tests compare them with MuJoCo's own ``xpos`` / ``site_xpos`` and the
end effectors with :func:`~mimic_envs.robots.kinematics.leg_fk`), so the env needs no
``mj_kinematics`` call per robot after the physics step. Both functions are written as a few
whole-array operations: at small N their cost is the number of numpy calls, not the data.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mimic_envs.envs.batch_state import array_namespace
from mimic_envs.robots import LEGS, RobotSpec

NUM_LINK_POINTS = 3 * len(LEGS)
"""Rows of :func:`leg_points`: 4 thighs, 4 calves, 4 end effectors."""
EE_ROWS = slice(2 * len(LEGS), 3 * len(LEGS))
"""The end-effector rows of :func:`leg_points`."""


def _quat_products_to_matrix() -> np.ndarray:
    # R = P C: P = the 16 products q_a q_b of (w, x, y, z), C their weights in each of the 9
    # entries: the homogeneous form of the standard formula (R_00 = ww + xx - yy - zz, the
    # 1 of 1 - 2 (yy + zz) written as |q|^2 = 1 for a unit quaternion), so that no identity
    # is added afterwards
    c = np.zeros((4, 4, 3, 3))
    w, x, y, z = range(4)
    for (i, j), terms in {
        (0, 0): ((w, w, 1), (x, x, 1), (y, y, -1), (z, z, -1)), (0, 1): ((x, y, 2), (w, z, -2)),
        (0, 2): ((x, z, 2), (w, y, 2)), (1, 0): ((x, y, 2), (w, z, 2)),
        (1, 1): ((w, w, 1), (x, x, -1), (y, y, 1), (z, z, -1)), (1, 2): ((y, z, 2), (w, x, -2)),
        (2, 0): ((x, z, 2), (w, y, -2)), (2, 1): ((y, z, 2), (w, x, 2)),
        (2, 2): ((w, w, 1), (x, x, -1), (y, y, -1), (z, z, 1)),
    }.items():  # fmt: skip
        for a, b, weight in terms:
            c[a, b, i, j] = weight
    return c.reshape(16, 9)


_Q2M = _quat_products_to_matrix()


_DEVICE_CONSTS: dict[tuple[Any, ...], Any] = {}


def _like(x: np.ndarray, q: Any) -> Any:
    """Constant ``x`` as an array of ``q``'s type, device and dtype (moved once, then cached)."""
    key = (id(x), str(q.device), str(q.dtype))
    hit = _DEVICE_CONSTS.get(key)
    if hit is None or hit[0] is not x:  # the array itself is kept, so its id stays its own
        xp = array_namespace(q)
        hit = _DEVICE_CONSTS[key] = (x, xp.asarray(np.array(x), dtype=q.dtype, device=q.device))
    return hit[1]


def quat_to_matrix(q: Any) -> Any:
    """Rotation matrices (N, 3, 3), body -> world, of unit quaternions (N, 4) (w, x, y, z)."""
    n = q.shape[0]
    products = (q[:, :, None] * q[:, None, :]).reshape(n, 16)
    if isinstance(q, np.ndarray):
        return (products @ _Q2M).reshape(n, 3, 3)
    return (products @ _like(_Q2M, q)).reshape(n, 3, 3)


def leg_points(spec: RobotSpec, joint_pos: Any) -> Any:
    """Thigh and calf body origins and end-effector points (N, 12, 3) in the base frame.

    Rows 0-3 thighs, 4-7 calves, 8-11 end effectors, each FL, FR, RL, RR.
    """
    n = joint_pos.shape[0]
    q = joint_pos.reshape(n, len(LEGS), 3)
    on_host = isinstance(joint_pos, np.ndarray)
    xp = np if on_host else array_namespace(joint_pos)
    cos, sin = xp.cos(q), xp.sin(q)
    ch, sh, ct, st = cos[..., 0], sin[..., 0], cos[..., 1], sin[..., 1]
    theta = q[..., 1] + q[..., 2]
    cth, sth = xp.cos(theta), xp.sin(theta)
    d, l1, l2, fx = spec.thigh_offsets_y, spec.thigh_length, spec.calf_length, spec.foot_offset_x
    hip = spec.hip_offsets
    if on_host:
        out = np.empty((n, NUM_LINK_POINTS, 3))
    else:  # the spec's arrays on the device, in the state's dtype
        d, hip = _like(d, joint_pos), _like(hip, joint_pos)
        out = xp.empty((n, NUM_LINK_POINTS, 3), dtype=joint_pos.dtype, device=joint_pos.device)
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
