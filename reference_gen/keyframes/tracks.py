"""Keyframes -> dense motion: interpolated base pose and feet, IK, FK, contacts, wheel speeds."""

from __future__ import annotations

import datetime as _dt
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mimic_envs.references import MIN_DURATION_S, Reference
from mimic_envs.robots import RobotSpec
from reference_gen.keyframes.interpolation import interpolate_rotation, interpolate_track
from reference_gen.keyframes.keyframe import Keyframe, finite_array
from reference_gen.keyframes.solve import alternative_branch, solve_legs
from reference_gen.validation.executor import forward_kinematics
from reference_gen.validation.slip import rolling_wheels
from reference_gen.validation.unit_tests import (
    UnitTestSettings,
    clearance_from_arrays,
    contact_flags,
)

PHASE_MATCH = 1e-9
"""A sampled phase this close to a keyframe's phase takes that keyframe's exact pose."""
MAX_DURATION_S = 60.0
"""Longest keyframed motion, seconds."""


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
        """Validate the values.

        Raises:
            ValueError: a duration outside [0.1, 60] s, or a cycle offset that is not 3 finite
                numbers.
        """
        d = float(self.duration_s)
        if not (np.isfinite(d) and MIN_DURATION_S <= d <= MAX_DURATION_S):
            raise ValueError(
                f"duration must be between {MIN_DURATION_S:g} and {MAX_DURATION_S:g} seconds, "
                f"got {self.duration_s!r}"
            )
        object.__setattr__(self, "duration_s", d)
        offset = finite_array(self.cycle_offset, (3,), "cycle_offset", "x, y, yaw")
        object.__setattr__(self, "cycle_offset", tuple(float(v) for v in offset))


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

    A leg has two IK solutions (its foot below or above the hip's sideways plane); the usual
    one is below. Around a keyframe whose direct angles are the other solution, that one is
    followed, switching where the two meet (closest) between it and its neighbours.

    Raises:
        UnreachableTargetError: an interpolated target is out of reach (leg, phase, distance).
    """
    q = solve_legs(spec, pose.feet, pose.phases)
    if any(k.joint_pos is not None for k in keyframes):
        q = _follow_direct_branches(spec, keyframes, pose, q, cyclic)
    at = _keyframe_at(keyframes, pose.phases, cyclic)
    for n, i in enumerate(at):
        if i >= 0 and keyframes[i].joint_pos is not None:
            q[n] = keyframes[i].joint_pos
    return q


def _keyframe_branches(spec: RobotSpec, keyframes: Sequence[Keyframe]) -> np.ndarray:
    """(K, 4) True where keyframe k's direct angles of a leg are the alternative IK solution."""
    out = np.zeros((len(keyframes), 4), dtype=bool)
    for i, k in enumerate(keyframes):
        if k.joint_pos is None:
            continue
        usual = solve_legs(spec, k.feet[None])[0].reshape(4, 3)
        other = alternative_branch(spec, k.feet[None], usual.reshape(1, 12))[0].reshape(4, 3)
        mine = k.joint_pos.reshape(4, 3)
        out[i] = np.abs(mine - other).max(axis=1) < np.abs(mine - usual).max(axis=1)
    return out


def _follow_direct_branches(
    spec: RobotSpec, keyframes: Sequence[Keyframe], pose: Pose, q: np.ndarray, cyclic: bool
) -> np.ndarray:
    """``q`` with each leg on the IK solution of its nearest keyframes (see joint_angles)."""
    wants = _keyframe_branches(spec, keyframes)
    if not wants.any():
        return q
    other = alternative_branch(spec, pose.feet, q)
    n = len(pose.phases)
    anchors = np.rint(np.array([k.phase for k in keyframes]) * (n - 1)).astype(int)
    if cyclic:
        anchors %= n - 1
    out = q.copy()
    for leg in range(4):
        js = slice(3 * leg, 3 * leg + 3)
        gap = np.abs(q[:, js] - other[:, js]).max(axis=1)
        use = _branch_per_frame(anchors, wants[:, leg], gap, cyclic)
        out[use, js] = other[use, js]
    return out


def _branch_per_frame(
    anchors: np.ndarray, wants: np.ndarray, gap: np.ndarray, cyclic: bool
) -> np.ndarray:
    """(N,) True on the frames that take the alternative solution: each keyframe's frame takes
    the one it wants; between two keyframes that differ, the switch is at the frame where the
    two solutions are closest (``gap``); before the first / after the last keyframe (cyclic:
    across the wrap) frames follow the nearest one."""
    n = len(gap)
    order = np.argsort(anchors, kind="stable")
    a, w = anchors[order], wants[order]
    use = np.zeros(n, dtype=bool)
    use[: a[0] + 1] = w[0]
    use[a[-1] :] = w[-1]
    spans = list(zip(a[:-1], a[1:], w[:-1], w[1:], strict=True))
    if cyclic:
        # frame n - 1 is phase 1 = phase 0: the wrap runs over frames a[-1] .. n - 2, 0 .. a[0]
        spans.append((a[-1], a[0] + n - 1, w[-1], w[0]))
    for lo, hi, w_lo, w_hi in spans:
        idx = np.arange(lo, hi + 1) % (n - 1) if cyclic else np.arange(lo, hi + 1)
        if w_lo == w_hi:
            use[idx] = w_lo
            continue
        cut = 1 + int(np.argmin(gap[idx[1:-1]])) if len(idx) > 2 else 1
        use[idx[:cut]] = w_lo
        use[idx[cut:]] = w_hi
    if cyclic:
        use[n - 1] = use[0]
    return use


def keyed_wheels(
    keyframes: Sequence[Keyframe], phases: np.ndarray, rolling: np.ndarray, cyclic: bool
) -> np.ndarray:
    """Wheel speeds (N, 4): ``rolling`` plus the keyed keyframes' differences from it,
    interpolated between keyframes (one without wheel speeds differs by 0, so it rolls)."""
    if all(k.wheel_vel is None for k in keyframes):
        return rolling
    diff = [
        np.zeros(4)
        if k.wheel_vel is None
        else k.wheel_vel - [np.interp(k.phase, phases, rolling[:, w]) for w in range(4)]
        for k in keyframes
    ]
    kp = [k.phase for k in keyframes]
    return rolling + interpolate_track(kp, diff, phases, cyclic, 0.0)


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
        rolling = rolling_wheels(spec, ref, low)
        wheels = keyed_wheels(keyframes, phases, rolling, timing.cyclic)
    contacts = contact_flags(Reference(wheel_vel=wheels, contacts=low, **arrays), spec, s)
    near = _nearest_keyframe(keyframes, phases, timing.cyclic)
    for n, i in enumerate(near):
        over = keyframes[i].contacts
        if over is not None:
            contacts[n] = [c if o is None else o for c, o in zip(contacts[n], over, strict=True)]
    return Reference(wheel_vel=wheels, contacts=contacts, **arrays)
