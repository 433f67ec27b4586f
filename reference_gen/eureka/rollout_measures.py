"""Per-robot measurements over a rollout that the task fitness functions are built from.

Every function takes a :class:`~reference_gen.eureka.rollout.Rollout` of shape (T, N, ...)
and returns one value per robot, shape (N,) (or (T, N) where it says so). Units: m, s, rad.
"""

from __future__ import annotations

import numpy as np

from mimic_envs.ground import rotations
from reference_gen.eureka.rollout import Rollout

__all__ = [
    "heading",
    "heading_speed",
    "integrated_rate",
    "max_travel",
    "min_height",
    "rear_up",
    "upright_fraction",
    "yaw_unwrapped",
]


def heading(rollout: Rollout) -> np.ndarray:
    """(T, N) yaw of the base (heading about world z), rad, in (-pi, pi]."""
    return rotations.quat_yaw(rollout.base_quat)


def yaw_unwrapped(rollout: Rollout) -> np.ndarray:
    """(T, N) heading relative to the first step, unwrapped (keeps counting past pi), rad."""
    yaw = np.unwrap(heading(rollout), axis=0)
    return yaw - yaw[:1]


def heading_speed(rollout: Rollout) -> np.ndarray:
    """(N,) mean speed along the initial heading: displacement projected on it / duration."""
    h0 = heading(rollout)[0]
    d = rollout.base_pos[-1, :, :2] - rollout.base_pos[0, :, :2]
    along = d[:, 0] * np.cos(h0) + d[:, 1] * np.sin(h0)
    return along / max(rollout.duration_s - rollout.dt, rollout.dt)


def integrated_rate(rollout: Rollout, axis: int, *, body: bool = True) -> np.ndarray:
    """(N,) angular velocity about ``axis`` (0 x, 1 y, 2 z) integrated over time, rad.

    Body frame by default: about body y this is the total pitch rotation of a flip (positive
    nose down), about body x the total roll. ``body=False`` integrates the world-frame rate
    (about world z: the total turn).
    """
    rate = rollout.base_ang_vel_b if body else rollout.base_ang_vel
    return rate[:, :, axis].sum(axis=0) * rollout.dt


def upright_fraction(rollout: Rollout, max_tilt_rad: float = np.pi / 4) -> np.ndarray:
    """(N,) fraction of steps with the torso tilted less than ``max_tilt_rad`` from level."""
    return np.mean(rollout.projected_gravity[:, :, 2] <= -np.cos(max_tilt_rad), axis=0)


def min_height(rollout: Rollout) -> np.ndarray:
    """(N,) lowest base height over the rollout, m."""
    return rollout.base_pos[:, :, 2].min(axis=0)


def max_travel(rollout: Rollout) -> np.ndarray:
    """(N,) farthest horizontal distance of the base from its start, m."""
    d = rollout.base_pos[:, :, :2] - rollout.base_pos[:1, :, :2]
    return np.linalg.norm(d, axis=-1).max(axis=0)


def rear_up(rollout: Rollout, clearance: float, radius: float) -> np.ndarray:
    """(T, N) both rear end effectors (RL, RR) off the ground and ``clearance`` m above it.

    ``radius`` is the end-effector radius (the point is that high when touching).
    """
    height = rollout.ee_pos[:, :, 2:, 2] - radius
    up = np.all(height >= clearance, axis=-1)
    return up & ~np.any(rollout.contacts[:, :, 2:], axis=-1)
