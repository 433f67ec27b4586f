"""Analytic leg kinematics of the Go2 / Go2-W legs (exact for the MJCF models, vectorized).

Each leg is a hip abduction joint (axis x) at ``spec.hip_offsets[leg]``, a thigh joint (axis y)
offset ``spec.thigh_offsets_y[leg]`` sideways, a knee (axis y) ``thigh_length`` below, and an
end-effector point ``(foot_offset_x, 0, -calf_length)`` in the calf frame. Positions are in the
base frame (x forward, y left, z up), angles in rad, joint order (hip, thigh, calf) per leg,
legs FL, FR, RL, RR.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mimic_envs.robots.spec import RobotSpec


@dataclass(frozen=True)
class IKResult:
    """Joint angles for target end-effector points, and where the targets were out of reach."""

    joint_pos: np.ndarray
    """(..., 12) joint angles, (hip, thigh, calf) x FL, FR, RL, RR."""
    reachable: np.ndarray
    """(..., 4) False where a target lies outside the leg's workspace (the leg is stretched
    towards it instead)."""
    error: np.ndarray
    """(..., 4) distance from each target to the point the returned angles reach, m."""


def leg_fk(spec: RobotSpec, joint_pos: np.ndarray) -> np.ndarray:
    """End-effector points (..., 4, 3) in the base frame for joint angles (..., 12)."""
    q = np.asarray(joint_pos, dtype=float).reshape(np.shape(joint_pos)[:-1] + (4, 3))
    qh, qt, qc = q[..., 0], q[..., 1], q[..., 2]
    l1, l2, fx = spec.thigh_length, spec.calf_length, spec.foot_offset_x
    theta = qt + qc
    x = -l1 * np.sin(qt) + fx * np.cos(theta) - l2 * np.sin(theta)
    z = -l1 * np.cos(qt) - fx * np.sin(theta) - l2 * np.cos(theta)
    d = spec.thigh_offsets_y
    y_rot = d * np.cos(qh) - z * np.sin(qh)
    z_rot = d * np.sin(qh) + z * np.cos(qh)
    return np.stack([x, y_rot, z_rot], axis=-1) + spec.hip_offsets


def leg_ik(spec: RobotSpec, foot_pos: np.ndarray) -> IKResult:
    """Joint angles (..., 12) that put the end effectors at ``foot_pos`` (..., 4, 3), base frame.

    The solution keeps the knee bent backwards (calf angle negative, as the Go2's calf range
    requires) and the foot below the hip. Targets out of reach are clamped to the workspace
    boundary and reported in :attr:`IKResult.reachable`.
    """
    p = np.asarray(foot_pos, dtype=float) - spec.hip_offsets
    px, py, pz = p[..., 0], p[..., 1], p[..., 2]
    d = spec.thigh_offsets_y
    l1 = spec.thigh_length
    fx, l2 = spec.foot_offset_x, spec.calf_length
    l2e = np.hypot(fx, l2)  # effective calf: knee to end-effector point
    beta = np.arctan2(-fx, l2)  # angle of that line from the calf axis

    r2 = py * py + pz * pz
    lateral_ok = r2 >= d * d
    z_leg = -np.sqrt(np.maximum(r2 - d * d, 0.0))
    qh = np.arctan2(pz, py) - np.arctan2(z_leg, d)
    qh = (qh + np.pi) % (2 * np.pi) - np.pi

    dist = np.hypot(px, z_leg)
    reach_max = l1 + l2e
    reach_min = abs(l1 - l2e) + 1e-9
    radial_ok = (dist <= reach_max + 1e-9) & (dist >= reach_min)
    dist_c = np.clip(dist, reach_min, reach_max)
    cos_k = (dist_c**2 - l1 * l1 - l2e * l2e) / (2 * l1 * l2e)
    qc_eff = -np.arccos(np.clip(cos_k, -1.0, 1.0))
    u, w = -px, -z_leg
    qt = np.arctan2(u, w) - np.arctan2(l2e * np.sin(qc_eff), l1 + l2e * np.cos(qc_eff))
    qc = qc_eff - beta

    q = np.stack([qh, qt, qc], axis=-1)
    q = q.reshape(q.shape[:-2] + (12,))
    err = np.linalg.norm(leg_fk(spec, q) - np.asarray(foot_pos, dtype=float), axis=-1)
    return IKResult(joint_pos=q, reachable=lateral_ok & radial_ok, error=err)
