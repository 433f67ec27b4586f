"""Interpolation between keyframes: shape-preserving cubics for positions, slerp for rotation.

Positions (base position, the four base-frame foot targets, wheel speeds given directly) use
piecewise cubic Hermite interpolation with Fritsch-Carlson (PCHIP) slopes: the curve passes
through every keyframe, is smooth (continuous first derivative), and never overshoots between
two keyframes. A foot held on the ground at two consecutive keyframes therefore stays on the
ground between them instead of dipping below it, as a plain cubic spline would.

The base orientation is interpolated by spherical linear interpolation (slerp) between
consecutive keyframes' quaternions, along the shorter arc; whether that turns the base the way
the keyframes' angles say is :mod:`reference_gen.keyframes.turns`' concern (a flip needs
keyframes in between).

Cyclic motions wrap around: the keyframe at phase 0 is repeated at phase 1, shifted by the
cycle's root offset (forward / sideways displacement and yaw change per cycle), and the slopes
at both ends come from the neighbours across the wrap.

Every function here uses only ``math`` and ``numpy`` and no module-level names, so
:func:`reference_gen.keyframes.program.to_program` copies their source verbatim into the
trajectory programs it writes; the program and the session interpolate identically.
"""

from __future__ import annotations

import numpy as np


def pchip_slopes(x, y):
    """Fritsch-Carlson slopes (K, D) of a monotone piecewise cubic through knots ``(x, y)``."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float).reshape(len(x), -1)
    h = np.diff(x)[:, None]
    delta = np.diff(y, axis=0) / h
    d = np.zeros_like(y)
    if len(x) == 2:
        d[:] = delta[0]
        return d
    w1 = 2.0 * h[1:] + h[:-1]
    w2 = h[1:] + 2.0 * h[:-1]
    same = delta[:-1] * delta[1:] > 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        harmonic = (w1 + w2) / (w1 / delta[:-1] + w2 / delta[1:])
    d[1:-1] = np.where(same, harmonic, 0.0)
    for end, (h0, h1, d0, d1) in (
        (0, (h[0], h[1], delta[0], delta[1])),
        (-1, (h[-1], h[-2], delta[-1], delta[-2])),
    ):
        s = ((2.0 * h0 + h1) * d0 - h0 * d1) / (h0 + h1)
        s = np.where(np.sign(s) != np.sign(d0), 0.0, s)
        s = np.where((np.sign(d0) != np.sign(d1)) & (np.abs(s) > 3.0 * np.abs(d0)), 3.0 * d0, s)
        d[end] = s
    return d


def pchip_eval(x, y, xs):
    """Evaluate the PCHIP interpolant of knots ``(x, y)`` (y: (K, ...)) at ``xs`` (clamped)."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    tail = y.shape[1:]
    flat = y.reshape(len(x), -1)
    xs = np.clip(np.asarray(xs, dtype=float), x[0], x[-1])
    if len(x) == 1:
        return np.broadcast_to(y[0], xs.shape + tail).copy()
    d = pchip_slopes(x, flat)
    k = np.clip(np.searchsorted(x, xs, side="right") - 1, 0, len(x) - 2)
    h = (x[k + 1] - x[k])[:, None]
    s = ((xs - x[k])[:, None]) / h
    h00 = 2 * s**3 - 3 * s**2 + 1
    h10 = s**3 - 2 * s**2 + s
    h01 = -2 * s**3 + 3 * s**2
    h11 = s**3 - s**2
    out = h00 * flat[k] + h10 * h * d[k] + h01 * flat[k + 1] + h11 * h * d[k + 1]
    return out.reshape(xs.shape + tail)


def wrap_knots(phases, values, offset):
    """Extend cyclic knots across the wrap: two keyframes before 0 and after 1 (shifted by
    ``offset``, the change of ``values`` over one cycle), and the phase-0 keyframe at 1."""
    p = np.asarray(phases, dtype=float)
    v = np.asarray(values, dtype=float)
    off = np.broadcast_to(np.asarray(offset, dtype=float), v.shape[1:])
    n = min(2, len(p))
    xp = np.concatenate([p[len(p) - n :] - 1.0, p, p[:n] + 1.0, [p[0] + 2.0]])
    vp = np.concatenate([v[len(p) - n :] - off, v, v[:n] + off, v[:1] + 2.0 * off])
    keep = np.concatenate([[True], np.diff(xp) > 1e-12])
    return xp[keep], vp[keep]


def interpolate_track(phases, values, xs, cyclic, offset=0.0):
    """Values (len(xs), ...) of a keyframed channel at phases ``xs``: PCHIP, wrapped if cyclic."""
    p = np.asarray(phases, dtype=float)
    v = np.asarray(values, dtype=float)
    if cyclic:
        p, v = wrap_knots(p, v, offset)
    return pchip_eval(p, v, xs)


def quat_from_rpy(rpy):
    """Unit quaternions (w, x, y, z) of (roll, pitch, yaw), R = Rz(yaw) Ry(pitch) Rx(roll)."""
    rpy = np.asarray(rpy, dtype=float)
    hr, hp, hy = np.moveaxis(rpy * 0.5, -1, 0)
    cr, sr, cp, sp, cy, sy = np.cos(hr), np.sin(hr), np.cos(hp), np.sin(hp), np.cos(hy), np.sin(hy)
    return np.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        axis=-1,
    )


def quat_to_rpy(q):
    """(roll, pitch, yaw) of unit quaternions (w, x, y, z); pitch in [-pi/2, pi/2]."""
    w, x, y, z = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)


def quat_slerp(a, b, t):
    """Slerp from unit quaternions ``a`` (t = 0) to ``b`` (t = 1) along the shorter arc."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    t = np.asarray(t, dtype=float)[..., None]
    dot = np.sum(a * b, axis=-1, keepdims=True)
    b = np.where(dot < 0.0, -b, b)
    theta = np.arccos(np.clip(np.abs(dot), -1.0, 1.0))
    sin_theta = np.sin(theta)
    near = sin_theta < 1e-6
    safe = np.where(near, 1.0, sin_theta)
    wa = np.where(near, 1.0 - t, np.sin((1.0 - t) * theta) / safe)
    wb = np.where(near, t, np.sin(t * theta) / safe)
    q = wa * a + wb * b
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def interpolate_rotation(phases, rpy, xs, cyclic, yaw_offset=0.0):
    """Base quaternions (len(xs), 4) at phases ``xs``: slerp between the keyframes' (r, p, y).

    Cyclic motions wrap: the last keyframe (turned back by ``yaw_offset``, the heading change
    per cycle) stands again one cycle earlier, the first one (turned by it) one cycle later.
    """
    p = np.asarray(phases, dtype=float)
    e = np.asarray(rpy, dtype=float).reshape(len(p), 3)
    xs = np.asarray(xs, dtype=float)
    if cyclic:
        turn = np.array([0.0, 0.0, yaw_offset])
        p = np.concatenate([[p[-1] - 1.0], p, [p[0] + 1.0]])
        e = np.concatenate([(e[-1] - turn)[None], e, (e[0] + turn)[None]])
    q = quat_from_rpy(e)
    if len(p) == 1:
        return np.broadcast_to(q[0], xs.shape + (4,)).copy()
    xc = np.clip(xs, p[0], p[-1])
    k = np.clip(np.searchsorted(p, xc, side="right") - 1, 0, len(p) - 2)
    t = (xc - p[k]) / (p[k + 1] - p[k])
    return quat_slerp(q[k], q[k + 1], t)
