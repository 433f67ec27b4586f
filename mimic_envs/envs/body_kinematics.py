"""Vectorized base-frame kinematics of N robots: rotation matrices and leg points.

The leg points follow the analytic leg chain of :mod:`mimic_envs.robots.kinematics` (exact
for the MJCF models: the tests compare them with MuJoCo's own ``xpos`` / ``site_xpos`` and the
end effectors with :func:`~mimic_envs.robots.kinematics.leg_fk`), so the env needs no
``mj_kinematics`` call per robot after the physics step. Both functions are written as a few
whole-array operations: at small N their cost is the number of numpy calls, not the data.
:class:`LegPointMap` is :func:`leg_points` again as one linear map of trigonometric features
(fewer calls still), for the fused numpy step of :mod:`.fused_step`.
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


class LegPointMap:
    """:func:`~mimic_envs.envs.body_kinematics.leg_points` as one linear map of per-leg
    trigonometric features, flattened: (N, 12) joint angles -> (N, 36) points.

    Every coordinate of the thigh, calf and end-effector points is a hip offset plus link
    lengths times products of sines and cosines of the hip angle h, the thigh angle t and the
    knee angle theta = t + calf. One matrix product gives the angles (with cosines as sines
    shifted by pi/2, and a constant pi/2 whose sine is 1), one ``sin`` their sines, and every
    feature is a product of two of them: ``(cos h, sin h, sin t, cos theta, sin theta) x 1``
    and ``(cos t, sin theta, cos theta) x (sin h, cos h)``. The points are then
    ``features @ C + offset``, with C built here from the spec (the tests compare the map with
    ``leg_points``).
    """

    def __init__(self, spec: RobotSpec) -> None:
        legs, nj = len(LEGS), spec.num_joints
        d, fx = spec.thigh_offsets_y, spec.foot_offset_x
        l1, l2 = spec.thigh_length, spec.calf_length
        # angle columns: for each leg h, t, theta as cosines, then as sines; last: the constant
        names = [(g, j, f) for f in ("cos", "sin") for g in range(legs) for j in ("h", "t", "th")]
        col = {key: k for k, key in enumerate(names)}
        one = len(names)
        angle_map = np.zeros((nj, one + 1))
        phase = np.zeros(one + 1)
        for (g, j, f), k in col.items():
            for joint in {"h": (0,), "t": (1,), "th": (1, 2)}[j]:
                angle_map[3 * g + joint, k] = 1.0
            phase[k] = np.pi / 2 if f == "cos" else 0.0
        phase[one] = np.pi / 2  # sin(pi / 2) = 1: the linear features' second factor
        self._angle_map, self._phase = angle_map, phase
        # features: (u, w) column pairs; C maps them to (3 points x legs x xyz)
        pairs, coef = [], []

        def feature(u: tuple[str, str], w: tuple[str, str] | None, terms: list[tuple]) -> None:
            for g in range(legs):
                pairs.append((col[g, u[1], u[0]], one if w is None else col[g, w[1], w[0]]))
                c = np.zeros((3, legs, 3))
                for point, axis, value in terms:
                    c[point, g, axis] = value(g)
                coef.append(c.ravel())

        dy = lambda g: d[g]  # noqa: E731
        knee, ee = (1, 2), (2,)
        feature(("cos", "h"), None, [(p, 1, dy) for p in range(3)])  # y += d ch
        feature(("sin", "h"), None, [(p, 2, dy) for p in range(3)])  # z += d sh
        feature(("sin", "t"), None, [(p, 0, lambda g: -l1) for p in knee])  # x -= l1 st
        feature(("cos", "th"), None, [(p, 0, lambda g: fx) for p in ee])  # x += fx cth
        feature(("sin", "th"), None, [(p, 0, lambda g: -l2) for p in ee])  # x -= l2 sth
        feature(("cos", "t"), ("sin", "h"), [(p, 1, lambda g: l1) for p in knee])
        feature(("cos", "t"), ("cos", "h"), [(p, 2, lambda g: -l1) for p in knee])
        feature(("sin", "th"), ("sin", "h"), [(p, 1, lambda g: fx) for p in ee])
        feature(("cos", "th"), ("sin", "h"), [(p, 1, lambda g: l2) for p in ee])
        feature(("sin", "th"), ("cos", "h"), [(p, 2, lambda g: -fx) for p in ee])
        feature(("cos", "th"), ("cos", "h"), [(p, 2, lambda g: -l2) for p in ee])
        self._u = np.array([u for u, _ in pairs], dtype=np.intp)
        self._w = np.array([w for _, w in pairs], dtype=np.intp)
        self._uw = np.concatenate([self._u, self._w])
        self._coef = np.array(coef)
        self._offset = np.tile(spec.hip_offsets, (3, 1)).ravel()

    def __call__(self, joint_pos: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Flattened points (N, 36): thighs, calves, end effectors, each FL FR RL RR x xyz."""
        sines = joint_pos @ self._angle_map
        sines += self._phase
        np.sin(sines, out=sines)
        pairs = sines.take(self._uw, axis=1)  # each feature's two factors, side by side
        m = len(self._u)
        features = pairs[:, :m] * pairs[:, m:]
        return np.add(features @ self._coef, self._offset, out=out)
