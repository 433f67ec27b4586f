"""Keyframes -> dense motion: interpolated base pose and feet, IK, FK, contacts, wheel speeds."""

from __future__ import annotations

import datetime as _dt
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mimic_envs.references import Reference
from mimic_envs.robots import RobotSpec
from reference_gen.keyframes.interpolation import interpolate_rotation, interpolate_track
from reference_gen.keyframes.keyframe import Keyframe
from reference_gen.keyframes.solve import solve_legs
from reference_gen.validation.executor import forward_kinematics
from reference_gen.validation.slip import rolling_wheel_velocities
from reference_gen.validation.unit_tests import (
    UnitTestSettings,
    clearance_from_arrays,
    contact_flags,
)

PHASE_MATCH = 1e-9
"""A sampled phase this close to a keyframe's phase takes that keyframe's exact pose."""


@dataclass(frozen=True)
class Timing:
    """Motion-wide settings of a keyframe session."""

    duration_s: float = 1.0
    """Seconds for phase 0 -> 1."""
    cyclic: bool = False
    """The motion repeats; phase 1 is phase 0 of the next cycle, shifted by ``cycle_offset``."""
    aerial: bool = False
    """The motion has flight phases (the feet-air-time unit test is skipped)."""
    cycle_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Cyclic motions: base displacement per cycle (forward x, sideways y, m; yaw, rad)."""

    def __post_init__(self) -> None:
        d = float(self.duration_s)
        if not (np.isfinite(d) and 0.0 < d <= 60.0):
            raise ValueError(f"duration must be in (0, 60] seconds, got {self.duration_s!r}")
        object.__setattr__(self, "duration_s", d)
        object.__setattr__(self, "cycle_offset", tuple(float(v) for v in self.cycle_offset))


@dataclass(frozen=True)
class Pose:
    """Interpolated poses at N phases."""

    phases: np.ndarray
    base_pos: np.ndarray
    """(N, 3) world frame."""
    base_quat: np.ndarray
    """(N, 4) (w, x, y, z)."""
    feet: np.ndarray
    """(N, 4, 3) base frame."""


def sample_pose(keyframes: Sequence[Keyframe], timing: Timing, phases: np.ndarray) -> Pose:
    """Base pose and base-frame foot targets interpolated at ``phases`` (see interpolation)."""
    if not keyframes:
        raise ValueError("the session has no keyframes; add one first")
    xs = np.atleast_1d(np.asarray(phases, dtype=float))
    kp = np.array([k.phase for k in keyframes])
    dx, dy, dyaw = timing.cycle_offset
    base = interpolate_track(
        kp, [k.base_pos for k in keyframes], xs, timing.cyclic, np.array([dx, dy, 0.0])
    )
    quat = interpolate_rotation(kp, [k.base_rpy for k in keyframes], xs, timing.cyclic, dyaw)
    feet = interpolate_track(kp, [k.feet for k in keyframes], xs, timing.cyclic, 0.0)
    return Pose(phases=xs, base_pos=base, base_quat=quat, feet=feet)


def _keyframe_at(keyframes: Sequence[Keyframe], phases: np.ndarray, cyclic: bool) -> np.ndarray:
    """Index of the keyframe exactly at each phase (-1 where none); cyclic: phase 1 is 0."""
    out = np.full(len(phases), -1)
    for i, k in enumerate(keyframes):
        hit = np.abs(phases - k.phase) <= PHASE_MATCH
        if cyclic and k.phase <= PHASE_MATCH:
            hit |= np.abs(phases - 1.0) <= PHASE_MATCH
        out[hit] = i
    return out


def _nearest_keyframe(keyframes: Sequence[Keyframe], phases: np.ndarray, cyclic: bool):
    kp = np.array([k.phase for k in keyframes])
    d = np.abs(phases[:, None] - kp[None, :])
    if cyclic:
        d = np.minimum(d, 1.0 - d)
    return np.argmin(d, axis=1)


def joint_angles(
    spec: RobotSpec, keyframes: Sequence[Keyframe], pose: Pose, cyclic: bool
) -> np.ndarray:
    """(N, 12) leg angles: IK of the interpolated feet; a keyframe's direct angles at its phase.

    Raises:
        UnreachableTargetError: an interpolated target is out of reach (leg, phase, distance).
    """
    q = solve_legs(spec, pose.feet, pose.phases)
    at = _keyframe_at(keyframes, pose.phases, cyclic)
    for n, i in enumerate(at):
        if i >= 0 and keyframes[i].joint_pos is not None:
            q[n] = keyframes[i].joint_pos
    return q


def build_reference(
    spec: RobotSpec,
    keyframes: Sequence[Keyframe],
    timing: Timing,
    frames: int,
    *,
    skill: str = "Custom",
    meta: dict | None = None,
    settings: UnitTestSettings | None = None,
) -> Reference:
    """The :class:`Reference` of the keyframed motion sampled at ``frames`` phases t / T.

    Raises:
        UnreachableTargetError: a target between keyframes is out of reach.
        ValueError: no keyframes, or fewer than 2 frames.
    """
    if frames < 2:
        raise ValueError(f"frames must be >= 2, got {frames}")
    s = settings or UnitTestSettings()
    phases = np.linspace(0.0, 1.0, int(frames))
    pose = sample_pose(keyframes, timing, phases)
    q = joint_angles(spec, keyframes, pose, timing.cyclic)
    foot_world = forward_kinematics(spec, pose.base_pos, pose.base_quat, q)
    clearance = clearance_from_arrays(spec, foot_world, q, pose.base_quat)
    low = clearance <= s.contact_tolerance
    full_meta = {
        "robot": spec.name,
        "skill": skill,
        "duration_s": timing.duration_s,
        "cyclic": timing.cyclic,
        "aerial": timing.aerial,
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    }
    full_meta.update(meta or {})
    arrays = {
        "base_pos": pose.base_pos,
        "base_quat": pose.base_quat,
        "joint_pos": q,
        "foot_pos": foot_world,
        "meta": full_meta,
    }
    # Height-only flags first: they give the finite-difference rates the reference derives,
    # from which the wheel speeds (rolling without slip, as the executor derives them) and
    # then the contact flags (low and planted, the unit tests' rule) follow.
    ref = Reference(wheel_vel=np.zeros((len(phases), spec.num_wheels)), contacts=low, **arrays)
    wheels = ref.wheel_vel
    if spec.has_wheels:
        rolling = rolling_wheel_velocities(
            spec,
            joint_pos=ref.joint_pos,
            base_quat=ref.base_quat,
            base_ang_vel=ref.base_ang_vel,
            joint_vel=ref.joint_vel,
            foot_vel=ref.foot_vel,
        )
        wheels = np.where(low, rolling, 0.0)
        if any(k.wheel_vel is not None for k in keyframes):
            values = [
                k.wheel_vel
                if k.wheel_vel is not None
                else wheels[np.argmin(np.abs(phases - k.phase))]
                for k in keyframes
            ]
            kp = [k.phase for k in keyframes]
            wheels = interpolate_track(kp, values, phases, timing.cyclic, 0.0)
    contacts = contact_flags(Reference(wheel_vel=wheels, contacts=low, **arrays), spec, s)
    near = _nearest_keyframe(keyframes, phases, timing.cyclic)
    for n, i in enumerate(near):
        over = keyframes[i].contacts
        if over is not None:
            contacts[n] = [c if o is None else o for c, o in zip(contacts[n], over, strict=True)]
    return Reference(wheel_vel=wheels, contacts=contacts, **arrays)
