"""Gait analysis by Waveform Morphology Analysis (paper, table "Comparison with Walk-These-Ways").

Pure functions over per-step arrays of one rollout (control rate), so they can be tested
without MuJoCo:

* **mean velocity** — mean forward speed of the base along its mean travel direction, m/s;
* **velocity error** — mean absolute error between the base's forward speed and the commanded
  (reference) speed, m/s;
* **periodic stability** — each gait cycle's joint-angle waveform is resampled to a fixed
  length (frequency-invariant), and the mean Pearson correlation of every cycle with the mean
  cycle is reported (1 = every cycle identical);
* **stance duty** — fraction of time the feet are on the ground, averaged over the feet, %;
* **cycle duration** — mean and standard deviation of the cycle length in control frames,
  cycles delimited by touchdowns of the front-left foot.
"""

from __future__ import annotations

import itertools
from dataclasses import asdict, dataclass

import numpy as np

WAVEFORM_SAMPLES = 50
"""Samples per normalized gait cycle."""


@dataclass(frozen=True)
class GaitMetrics:
    """Waveform Morphology Analysis of one rollout."""

    mean_velocity: float
    velocity_error: float
    periodic_stability: float
    stance_duty: float
    cycle_duration_frames: float
    cycle_duration_std: float
    cycles: int

    def to_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in asdict(self).items()}


def touchdowns(contact: np.ndarray) -> np.ndarray:
    """Frame indices where a contact signal (T,) switches from off to on."""
    c = np.asarray(contact, dtype=bool)
    return np.flatnonzero(~c[:-1] & c[1:]) + 1


def resample_cycle(x: np.ndarray, n: int = WAVEFORM_SAMPLES) -> np.ndarray:
    """Linearly resample a (L, D) waveform to (n, D)."""
    x = np.asarray(x, dtype=float)
    src = np.linspace(0.0, 1.0, x.shape[0])
    dst = np.linspace(0.0, 1.0, n)
    return np.stack([np.interp(dst, src, x[:, d]) for d in range(x.shape[1])], axis=1)


def periodic_stability(waveform: np.ndarray, starts: np.ndarray) -> float:
    """Mean correlation of each cycle (between consecutive ``starts``) with the mean cycle."""
    cycles = [resample_cycle(waveform[a:b]) for a, b in itertools.pairwise(starts) if b - a >= 3]
    if len(cycles) < 2:
        return float("nan")
    stack = np.stack(cycles)  # (C, n, D)
    mean = stack.mean(axis=0)
    corr = []
    for c in stack:
        a = (c - c.mean(0)).ravel()
        b = (mean - mean.mean(0)).ravel()
        denom = np.linalg.norm(a) * np.linalg.norm(b)
        corr.append(float(a @ b / denom) if denom > 1e-12 else 1.0)
    return float(np.mean(corr))


def analyze_gait(
    base_lin_vel: np.ndarray,
    joint_pos: np.ndarray,
    contacts: np.ndarray,
    commanded_velocity: np.ndarray | float,
    heading: np.ndarray | None = None,
) -> GaitMetrics:
    """Gait metrics of one rollout.

    Args:
        base_lin_vel: (T, 3) world-frame base velocity, m/s.
        joint_pos: (T, 12) leg joint angles, rad.
        contacts: (T, 4) end-effector contact flags.
        commanded_velocity: the reference's forward speed, m/s (scalar or (T,)).
        heading: (T, 2) unit travel direction in the ground plane; defaults to the direction
            of the mean velocity.
    """
    v = np.asarray(base_lin_vel, dtype=float)[:, :2]
    if heading is None:
        mean_v = v.mean(axis=0)
        norm = np.linalg.norm(mean_v)
        heading = np.broadcast_to(mean_v / norm if norm > 1e-9 else np.array([1.0, 0.0]), v.shape)
    forward = np.sum(v * heading, axis=1)
    cmd = np.broadcast_to(np.asarray(commanded_velocity, dtype=float), forward.shape)
    c = np.asarray(contacts, dtype=bool)
    starts = touchdowns(c[:, 0])
    lengths = np.diff(starts)
    return GaitMetrics(
        mean_velocity=float(forward.mean()),
        velocity_error=float(np.mean(np.abs(forward - cmd))),
        periodic_stability=periodic_stability(np.asarray(joint_pos, dtype=float), starts),
        stance_duty=float(100.0 * c.mean()),
        cycle_duration_frames=float(lengths.mean()) if lengths.size else float("nan"),
        cycle_duration_std=float(lengths.std()) if lengths.size else float("nan"),
        cycles=int(max(len(starts) - 1, 0)),
    )
