"""Opening an existing motion for editing: a reference file or a trajectory program -> keyframes.

A reference saved by the keyframe editor carries its keyframes in ``meta["keyframes"]`` and is
restored exactly. Any other reference (generated, built-in) is turned into as few keyframes as
reproduce it: starting from its end frames, the frame that the interpolation misses worst in
each gap between keyframes is added until every frame is within the tolerances.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np

from mimic_envs import references
from mimic_envs.ground import rotations
from mimic_envs.references import Reference
from mimic_envs.robots import RobotSpec
from mimic_envs.robots import load as load_robot
from mimic_envs.robots.kinematics import leg_fk, leg_ik
from reference_gen.keyframes.keyframe import Keyframe
from reference_gen.keyframes.solve import UnreachableTargetError, wrap_into_range
from reference_gen.keyframes.tracks import Timing, build_reference

TOLERANCE_M = 0.0005
"""Largest base / end-effector position error of a reopened reference, m."""
TOLERANCE_RAD = 0.002
"""Largest base rotation and joint angle error of a reopened reference, rad."""
TOLERANCE_WHEEL = 0.05
"""Largest wheel speed error of a reopened reference, rad/s."""


def nearest_euler(rpy: np.ndarray, near: np.ndarray) -> np.ndarray:
    """The (roll, pitch, yaw) of the same rotation as ``rpy`` that is closest to ``near``.

    Each rotation has two Euler triples, (r, p, y) and (r + pi, pi - p, y + pi), each up to
    multiples of 2 pi; picking the nearest keeps a flip's pitch counting past pi.
    """
    r, p, y = np.asarray(rpy, dtype=float)
    near = np.asarray(near, dtype=float)
    best, best_d = None, np.inf
    for cand in (np.array([r, p, y]), np.array([r + np.pi, np.pi - p, y + np.pi])):
        cand = cand + 2.0 * np.pi * np.round((near - cand) / (2.0 * np.pi))
        d = float(np.sum((cand - near) ** 2))
        if d < best_d:
            best, best_d = cand, d
    return best


def load_motion(path: str | Path, robot: str | None = None) -> Reference:
    """A reference from an ``.npz`` file, or from a trajectory program ``.py`` executed in the
    sandbox (``robot`` required).

    Raises:
        FileNotFoundError: no such file.
        ValueError: not a reference / program, or the program fails (its error message).
    """
    path = Path(path).expanduser()
    if not path.is_file():
        raise FileNotFoundError(f"file not found: {path}")
    if path.suffix == ".py":
        from reference_gen.validation.executor import execute_program

        if robot is None:
            raise ValueError(f"{path} is a trajectory program; say which robot it is for (--robot)")
        result = execute_program(path.read_text(), robot, meta={"generator": "program"})
        if result.reference is None:
            raise ValueError(f"program {path} does not run: {result.error}")
        return result.reference
    if path.suffix != ".npz":
        raise ValueError(
            f"{path} is neither a reference (.npz), a keyframe session (.json) nor a trajectory "
            "program (.py)"
        )
    return references.load_file(path)


def _frame_keyframes(spec: RobotSpec, ref: Reference) -> list[Keyframe]:
    """One candidate keyframe per frame of ``ref``."""
    rpy = rotations.quat_to_euler(ref.base_quat)
    for t in range(1, len(rpy)):
        rpy[t] = nearest_euler(rpy[t], rpy[t - 1])
    feet = leg_fk(spec, ref.joint_pos)
    ik = leg_ik(spec, feet)
    q_ik = wrap_into_range(spec, ik.joint_pos)
    direct = (np.abs(q_ik - ref.joint_pos).max(axis=1) > 1e-6) | ~ik.reachable.all(axis=1)
    last = ref.num_frames - 1
    out = []
    for t in range(ref.num_frames):
        out.append(
            Keyframe(
                phase=t / last,
                base_pos=ref.base_pos[t],
                base_rpy=rpy[t],
                feet=feet[t],
                joint_pos=ref.joint_pos[t] if direct[t] else None,
                wheel_vel=ref.wheel_vel[t] if spec.has_wheels else None,
            )
        )
    return out


def _frame_errors(ref: Reference, out: Reference) -> np.ndarray:
    """Per-frame error of ``out`` against ``ref``, in units of the tolerances (<= 1 is fine)."""
    e = [
        np.linalg.norm(out.base_pos - ref.base_pos, axis=1) / TOLERANCE_M,
        rotations.quat_angle(out.base_quat, ref.base_quat) / TOLERANCE_RAD,
        np.abs(out.joint_pos - ref.joint_pos).max(axis=1) / TOLERANCE_RAD,
        np.linalg.norm(out.foot_pos - ref.foot_pos, axis=2).max(axis=1) / TOLERANCE_M,
    ]
    if ref.wheel_vel.size:
        e.append(np.abs(out.wheel_vel - ref.wheel_vel).max(axis=1) / TOLERANCE_WHEEL)
    return np.max(e, axis=0)


def keyframes_from_reference(
    spec: RobotSpec, ref: Reference, timing: Timing, max_keyframes: int | None = None
) -> list[Keyframe]:
    """The fewest frames of ``ref`` (greedily, worst miss per gap first) whose interpolation
    reproduces every frame within the tolerances (or ``max_keyframes`` of them)."""
    cands = _frame_keyframes(spec, ref)
    last = ref.num_frames - 1
    chosen = {0} if timing.cyclic else {0, last}
    limit = max_keyframes or ref.num_frames
    while True:
        kfs = [cands[i] for i in sorted(chosen)]
        try:
            out = build_reference(spec, kfs, timing, ref.num_frames, skill=ref.skill)
        except UnreachableTargetError as exc:
            t = round((exc.phase or 0.0) * last)
            if t in chosen or len(chosen) >= limit:
                raise
            chosen.add(t)
            continue
        err = _frame_errors(ref, out)
        if err.max() <= 1.0 or len(chosen) >= limit:
            return kfs
        bounds = sorted(chosen) + [last + 1]
        added = False
        for a, b in itertools.pairwise(bounds):
            seg = np.arange(a + 1, min(b, last + 1))
            seg = seg[[s not in chosen for s in seg]]
            if timing.cyclic:
                seg = seg[seg < last]
            if seg.size and err[seg].max() > 1.0 and len(chosen) < limit:
                chosen.add(int(seg[np.argmax(err[seg])]))
                added = True
        if not added:  # the remaining misses sit on chosen frames (e.g. the cyclic end)
            return kfs


def session_from_reference(cls, ref: Reference, *, max_keyframes: int | None = None, **kwargs):
    """Build a ``KeyframeSession`` (class ``cls``) reproducing ``ref``."""
    spec = load_robot(ref.robot)
    meta = ref.meta
    stored = meta.get("keyframes") if meta.get("generator") == "keyframe" else None
    offset = (0.0, 0.0, 0.0)
    if ref.cyclic:
        d, dyaw = ref.cycle_offset
        offset = (float(d[0]), float(d[1]), float(dyaw))
    if stored:
        offset = tuple(meta.get("cycle_offset", offset))
    timing = Timing(ref.duration_s, ref.cyclic, ref.aerial, offset)
    if stored:
        kfs = [Keyframe.from_dict(d) for d in stored]
    else:
        kfs = keyframes_from_reference(spec, ref, timing, max_keyframes)
    args = {
        "duration_s": timing.duration_s,
        "cyclic": timing.cyclic,
        "aerial": timing.aerial,
        "cycle_offset": timing.cycle_offset,
        "keyframes": kfs,
        "frames": int(meta.get("frames", ref.num_frames)),
        "skill": ref.skill,
        "editing_time_s": float(meta.get("editing_time_s", 0.0)) if stored else 0.0,
    }
    robot = kwargs.pop("robot", None)
    if robot is not None and load_robot(robot).name != spec.name:
        raise ValueError(
            f"that reference is a {spec.name} motion; a session edits its reference's robot "
            f"(got robot={robot!r}): load a {robot} reference instead"
        )
    args.update(kwargs)
    return cls(spec, **args)
