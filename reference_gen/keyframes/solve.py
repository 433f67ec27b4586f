"""Leg solving for keyframes: analytic IK with joint limits, unreachable targets as errors, and
the Go2-W wheel speeds of rolling without slipping."""

from __future__ import annotations

import numpy as np

from mimic_envs.robots import LEGS, RobotSpec
from mimic_envs.robots.kinematics import leg_fk, leg_ik

REACH_TOLERANCE = 1e-4
"""A target further than this (m) from the point the IK solution reaches is unreachable."""
LIMIT_TOLERANCE = 1e-3
"""Slack on the joint ranges, rad (the unit tests allow the same)."""


class UnreachableTargetError(ValueError):
    """A foot target the leg cannot reach (out of its workspace, or only past a joint limit).

    Attributes: ``leg`` (``"FL"`` ...), ``distance`` (m out of reach; 0 for a limit
    violation), ``phase`` (where in the motion, when known).
    """

    def __init__(self, leg: str, distance: float, message: str, phase: float | None = None):
        self.leg = leg
        self.distance = float(distance)
        self.phase = phase
        super().__init__(message)


def wrap_into_range(spec: RobotSpec, q: np.ndarray) -> np.ndarray:
    """Shift joint angles by +-2 pi where that brings them into their range (same pose)."""
    lo, hi = spec.joint_lower, spec.joint_upper
    out = q.copy()
    for shift in (2.0 * np.pi, -2.0 * np.pi):
        moved = out + shift
        fix = ((out < lo - LIMIT_TOLERANCE) | (out > hi + LIMIT_TOLERANCE)) & (
            (moved >= lo - LIMIT_TOLERANCE) & (moved <= hi + LIMIT_TOLERANCE)
        )
        out = np.where(fix, moved, out)
    return out


def solve_legs(spec: RobotSpec, feet: np.ndarray, phases: np.ndarray | None = None) -> np.ndarray:
    """Joint angles (N, 12) placing the end effectors at base-frame targets ``feet`` (N, 4, 3).

    Raises:
        UnreachableTargetError: a target is out of reach (the message names the leg, the
            phase and the distance); the targets are never moved silently.
    """
    feet = np.asarray(feet, dtype=float).reshape(-1, 4, 3)
    ik = leg_ik(spec, feet)
    bad = (~ik.reachable) | (ik.error > REACH_TOLERANCE)
    if bad.any():
        dist = np.where(bad, ik.error, -1.0)
        frame, leg = np.unravel_index(int(np.argmax(dist)), dist.shape)
        raise unreachable_error(
            spec,
            LEGS[leg],
            feet[frame, leg],
            float(ik.error[frame, leg]),
            None if phases is None else float(phases[frame]),
            int(bad[:, leg].sum()),
        )
    return wrap_into_range(spec, ik.joint_pos)


def alternative_branch(spec: RobotSpec, feet: np.ndarray, usual: np.ndarray) -> np.ndarray:
    """The other IK solution (N, 12) of base-frame targets ``feet`` (N, 4, 3) whose usual
    solution (:func:`solve_legs`) is ``usual``: each foot on the other side of its hip's
    sideways plane (the leg swung over, e.g. a thigh past pi / 2 with the foot above the hip).

    The two meet where that plane holds the foot. Angles wrapped into range where possible.
    """
    feet = np.asarray(feet, dtype=float).reshape(-1, 4, 3)
    p = feet - spec.hip_offsets
    d = spec.thigh_offsets_y
    lateral = np.sqrt(np.maximum(p[..., 1] ** 2 + p[..., 2] ** 2 - d * d, 0.0))
    hip = np.arctan2(p[..., 2], p[..., 1]) - np.arctan2(lateral, d)
    # The leg's own plane holds the foot at (x, +lateral) instead of (x, -lateral): the usual
    # thigh / calf solution of the point turned half a turn about the thigh axis, thigh + pi.
    turned = spec.hip_offsets + np.stack([-p[..., 0], np.broadcast_to(d, hip.shape), -lateral], -1)
    q = leg_ik(spec, turned).joint_pos.reshape(-1, 4, 3).copy()
    q[..., 0] = (hip + np.pi) % (2.0 * np.pi) - np.pi
    q[..., 1] += np.pi
    return wrap_into_range(spec, q.reshape(-1, 12))


def unreachable_error(
    spec: RobotSpec,
    leg: str,
    target: np.ndarray,
    distance: float,
    phase: float | None,
    frames: int = 1,
) -> UnreachableTargetError:
    """The error for one out-of-reach target: too far from the hip (with the leg's reach), too
    close to it (with the nearest the folded calf allows), or inside the thigh's sideways
    offset."""
    k = LEGS.index(leg)
    l1, l2e = spec.thigh_length, float(np.hypot(spec.calf_length, spec.foot_offset_x))
    reach = l1 + l2e
    hip = spec.hip_offsets[k]
    p = np.asarray(target, dtype=float) - hip
    d = abs(float(spec.thigh_offsets_y[k]))
    side = float(np.hypot(p[1], p[2]))
    span = float(np.hypot(p[0], np.sqrt(max(side * side - d * d, 0.0))))
    # the calf folded to its limit brings the foot nearest to the thigh joint
    beta = float(np.arctan2(-spec.foot_offset_x, spec.calf_length))
    calf_lo = float(spec.joint_lower[3 * k + 2])
    nearest = float(np.sqrt(l1 * l1 + l2e * l2e + 2.0 * l1 * l2e * np.cos(calf_lo + beta)))
    where = "" if phase is None else f" at phase {phase:.3f}"
    more = f" ({frames} frames in all)" if frames > 1 else ""
    head = (
        f"{leg} foot target ({target[0]:+.3f}, {target[1]:+.3f}, {target[2]:+.3f}) m "
        f"(base frame){where}{more}"
    )
    at = f"hip at {hip[0]:+.3f}, {hip[1]:+.3f}, {hip[2]:+.3f}"
    if side < d - REACH_TOLERANCE:
        short = d - side
        msg = (
            f"{head} is {side:.3f} m from the {leg} hip's rotation axis (the x axis through the "
            f"{at}); the thigh sits {d:.4f} m out sideways, so the foot stays at least that far "
            f"from the axis ({short:.3f} m short): move the target out sideways or down"
        )
        return UnreachableTargetError(leg, short, msg, phase)
    if span < nearest:
        short = nearest - span
        cos_knee = np.clip((span * span - l1 * l1 - l2e * l2e) / (2.0 * l1 * l2e), -1.0, 1.0)
        needs = -float(np.arccos(cos_knee)) - beta
        msg = (
            f"{head} is {span:.3f} m from the {leg} thigh joint, {short:.3f} m too close: it "
            f"needs the calf at {needs:+.3f} rad, past its limit {calf_lo:+.3f}, which keeps "
            f"the foot at least {nearest:.3f} m from that joint ({at}); move the target away "
            "from the hip"
        )
        return UnreachableTargetError(leg, short, msg, phase)
    msg = (
        f"{head} is {distance:.3f} m out of reach; the {leg} leg reaches at most {reach:.3f} m "
        f"from its thigh joint ({at}); move the target closer to the hip"
    )
    return UnreachableTargetError(leg, distance, msg, phase)


def check_joint_limits(spec: RobotSpec, joint_pos: np.ndarray, phase: float | None) -> None:
    """Raise :class:`UnreachableTargetError` when a keyframe's joint angles leave their range
    (a NaN or infinite angle is out of range)."""
    q = np.asarray(joint_pos, dtype=float).reshape(12)
    lo, hi = spec.joint_lower, spec.joint_upper
    off = np.where(np.isfinite(q), np.maximum(lo - q, q - hi), np.inf)
    j = int(np.argmax(off))
    if off[j] > LIMIT_TOLERANCE:
        leg = LEGS[j // 3]
        where = "" if phase is None else f" at phase {phase:.3f}"
        if not np.isfinite(q[j]):
            raise UnreachableTargetError(
                leg, 0.0, f"{spec.joint_names[j]}{where} is {q[j]}; give a finite angle", phase
            )
        raise UnreachableTargetError(
            leg,
            0.0,
            f"{leg} foot target{where} needs {spec.joint_names[j]} = {q[j]:+.3f} rad, outside its "
            f"range {lo[j]:+.3f}..{hi[j]:+.3f} (off by {off[j]:.3f} rad); move the foot target "
            "or the joint angle back into the range",
            phase,
        )


def feet_of_joints(spec: RobotSpec, joint_pos: np.ndarray) -> np.ndarray:
    """Base-frame end-effector points (4, 3) of leg joint angles (12,)."""
    return leg_fk(spec, np.asarray(joint_pos, dtype=float).reshape(12))
