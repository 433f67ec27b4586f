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


def unreachable_error(
    spec: RobotSpec,
    leg: str,
    target: np.ndarray,
    distance: float,
    phase: float | None,
    frames: int = 1,
) -> UnreachableTargetError:
    """The error for one out-of-reach target, with the reach of the leg in the message."""
    k = LEGS.index(leg)
    reach = spec.thigh_length + np.hypot(spec.calf_length, spec.foot_offset_x)
    hip = spec.hip_offsets[k]
    where = "" if phase is None else f" at phase {phase:.3f}"
    more = f" ({frames} frames in all)" if frames > 1 else ""
    msg = (
        f"{leg} foot target ({target[0]:+.3f}, {target[1]:+.3f}, {target[2]:+.3f}) m "
        f"(base frame){where}{more} is {distance:.3f} m out of reach; the {leg} leg reaches "
        f"at most {reach:.3f} m from its thigh joint (hip at {hip[0]:+.3f}, {hip[1]:+.3f}, "
        f"{hip[2]:+.3f}); move the target closer to the hip"
    )
    return UnreachableTargetError(leg, distance, msg, phase)


def check_joint_limits(spec: RobotSpec, joint_pos: np.ndarray, phase: float | None) -> None:
    """Raise :class:`UnreachableTargetError` when a keyframe's joint angles leave their range."""
    q = np.asarray(joint_pos, dtype=float).reshape(12)
    lo, hi = spec.joint_lower, spec.joint_upper
    off = np.maximum(lo - q, q - hi)
    j = int(np.argmax(off))
    if off[j] > LIMIT_TOLERANCE:
        leg = LEGS[j // 3]
        where = "" if phase is None else f" at phase {phase:.3f}"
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
