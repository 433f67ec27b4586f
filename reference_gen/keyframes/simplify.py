"""Opening an existing motion for editing: a reference file or a trajectory program -> keyframes.

A reference saved by the keyframe editor carries its keyframes in ``meta["keyframes"]`` and is
restored exactly (as any opened session, a gap whose angles the interpolation does not follow
is re-expressed as the same orientations, see :mod:`reference_gen.keyframes.turns`). Any
other reference (generated, built-in) is turned into as few keyframes as reproduce it:
starting from its end frames (and enough frames between them that no two consecutive
keyframes turn the base by half a turn as its frames count it; a cyclic one's yaw offset
counts the whole turns of its cycle), the frame that the interpolation misses worst in each
gap between keyframes is added until every frame is within the tolerances. A keyframe keys
the wheel speeds only where they differ from rolling without slip.
"""

from __future__ import annotations

import ast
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
from reference_gen.keyframes.turns import MAX_TURN_RAD, euler_turn, nearest_euler
from reference_gen.sandbox import python_source
from reference_gen.validation.slip import rolling_wheels
from reference_gen.validation.unit_tests import UnitTestSettings, clearance_from_arrays

TOLERANCE_M = 0.0005
"""Largest base / end-effector position error of a reopened reference, m."""
TOLERANCE_RAD = 0.002
"""Largest base rotation and joint angle error of a reopened reference, rad."""
TOLERANCE_WHEEL = 0.05
"""Largest wheel speed error of a reopened reference where it keys wheel speeds, rad/s."""
ROLLING_TOLERANCE = 0.5
"""Wheel speeds within this (rad/s; 4 cm/s at the Go2-W's rim) of rolling without slip open as
rolling, unkeyed: a program's approximate rolling (WheelieRoll's constant 5.81 rad/s against
5.75-5.88) keeps rolling when the motion is retimed; genuine keys (a wheel spun in the air)
differ by whole rad/s."""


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

        source = path.read_text()
        robot = program_robot(path, source, robot)
        result = execute_program(source, robot, meta={"generator": "program"})
        if result.reference is None:
            raise ValueError(f"program {path} does not run: {result.error}")
        return result.reference
    if path.suffix != ".npz":
        raise ValueError(
            f"{path} is neither a reference (.npz), a keyframe session (.json) nor a trajectory "
            "program (.py)"
        )
    return references.load_file(path)


def program_robot(path: Path, source: str, robot: str | None, verb: str = "open") -> str:
    """The robot a program is run for: ``robot``, else the program's own ``ROBOT`` constant (the
    keyframe editor writes one); ``verb`` is what the fix tells the user to do with it
    (``"open"``, ``"check"``).

    Raises:
        ValueError: neither is given, or they contradict each other.
    """
    own = _robot_constant(source)
    if robot is not None and own is not None and load_robot(robot).name != load_robot(own).name:
        raise ValueError(
            f"{path} is a {own} program (ROBOT = {own!r}); {verb} it with --robot {own}, or "
            f"leave --robot out"
        )
    if robot is None and own is None:
        raise ValueError(f"{path} is a trajectory program; say which robot it is for (--robot)")
    return robot or own


def _robot_constant(source: str) -> str | None:
    """The string value of a module-level ``ROBOT = "..."`` in ``source``, or None."""
    try:
        tree = python_source.parse(source)
    except SyntaxError:
        return None  # the sandbox reports it when the program runs
    for node in tree.body:
        if (
            isinstance(node, ast.Assign)
            and any(isinstance(t, ast.Name) and t.id == "ROBOT" for t in node.targets)
            and isinstance(node.value, ast.Constant)
            and isinstance(node.value.value, str)
        ):
            return node.value.value
    return None


def _wheel_keys(spec: RobotSpec, ref: Reference) -> np.ndarray:
    """(N,) True on the frames whose wheel speeds differ from rolling without slip by more
    than ``ROLLING_TOLERANCE`` (all False without wheels)."""
    if not spec.has_wheels:
        return np.zeros(ref.num_frames, dtype=bool)
    clearance = clearance_from_arrays(spec, ref.foot_pos, ref.joint_pos, ref.base_quat)
    rolling = rolling_wheels(spec, ref, clearance <= UnitTestSettings().contact_tolerance)
    return np.abs(ref.wheel_vel - rolling).max(axis=1) > ROLLING_TOLERANCE


def _counted_rpy(ref: Reference) -> np.ndarray:
    """(N, 3) roll / pitch / yaw of ``ref``'s frames, each the Euler angles nearest the previous
    frame's (a flip's pitch or a spin's yaw counts on past pi)."""
    rpy = rotations.quat_to_euler(ref.base_quat)
    for t in range(1, len(rpy)):
        rpy[t] = nearest_euler(rpy[t], rpy[t - 1])
    return rpy


def _counted_yaw_offset(ref: Reference, yaw: float) -> float:
    """A cyclic ``ref``'s yaw change per cycle as its frames count it: ``yaw`` (the change
    within [-pi, pi)) plus the whole turns the base makes in the cycle (a spin in place
    turns 2 pi, not 0)."""
    rpy = _counted_rpy(ref)
    turned = float(rpy[-1, 2] - rpy[0, 2])
    return yaw + 2.0 * np.pi * round((turned - yaw) / (2.0 * np.pi))


def _frame_keyframes(spec: RobotSpec, ref: Reference, keyed: np.ndarray) -> list[Keyframe]:
    """One candidate keyframe per frame of ``ref``; wheel speeds keyed on the ``keyed`` frames
    only (elsewhere they roll)."""
    rpy = _counted_rpy(ref)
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
                wheel_vel=ref.wheel_vel[t] if keyed[t] else None,
            )
        )
    return out


def _frame_errors(ref: Reference, out: Reference, keyed: np.ndarray) -> np.ndarray:
    """Per-frame error of ``out`` against ``ref``, in units of the tolerances (<= 1 is fine)."""
    return np.max(list(_errors(ref, out, keyed).values()), axis=0)


def _errors(ref: Reference, out: Reference, keyed: np.ndarray) -> dict[str, np.ndarray]:
    """Per-frame errors of ``out`` against ``ref`` by kind, in units of the tolerances; wheel
    speeds count on the ``keyed`` frames (elsewhere both roll)."""
    e = {
        "base position": np.linalg.norm(out.base_pos - ref.base_pos, axis=1) / TOLERANCE_M,
        "base rotation": rotations.quat_angle(out.base_quat, ref.base_quat) / TOLERANCE_RAD,
        "joint angle": np.abs(out.joint_pos - ref.joint_pos).max(axis=1) / TOLERANCE_RAD,
        "end effector": np.linalg.norm(out.foot_pos - ref.foot_pos, axis=2).max(axis=1)
        / TOLERANCE_M,
    }
    if ref.wheel_vel.size:
        wheel = np.abs(out.wheel_vel - ref.wheel_vel).max(axis=1) / TOLERANCE_WHEEL
        e["wheel speed"] = np.where(keyed, wheel, 0.0)
    return e


def _split_wide_turns(cands: list[Keyframe], chosen: set[int], timing: Timing) -> None:
    """Add frames to ``chosen`` until no two consecutive ones turn the base by ``MAX_TURN_RAD``
    (the slerp between them would go the other way); cyclic: across the wrap too."""
    last = len(cands) - 1
    yaw = np.array([0.0, 0.0, timing.cycle_offset[2]])
    while True:
        frames = sorted(chosen)
        pairs = list(itertools.pairwise(frames))
        if timing.cyclic:
            pairs.append((frames[-1], last))
        wide = []
        for a, b in pairs:
            end = cands[0].base_rpy + yaw if timing.cyclic and b == last else cands[b].base_rpy
            if b - a > 1 and euler_turn(cands[a].base_rpy, end) >= MAX_TURN_RAD:
                wide.append((a + b) // 2)
        if not wide:
            return
        chosen.update(wide)


def keyframes_from_reference(
    spec: RobotSpec, ref: Reference, timing: Timing, max_keyframes: int | None = None
) -> tuple[list[Keyframe], str | None]:
    """The fewest frames of ``ref`` (greedily, worst miss per gap first) whose interpolation
    reproduces every frame within the tolerances (or ``max_keyframes`` of them), and a note
    when the copy is off by more than the tolerances (None when it is not).

    However low ``max_keyframes`` is, consecutive keyframes never turn the base by half a turn
    or more (the slerp between them would turn it the other way).
    """
    keyed = _wheel_keys(spec, ref)
    cands = _frame_keyframes(spec, ref, keyed)
    last = ref.num_frames - 1
    chosen = {0} if timing.cyclic else {0, last}
    _split_wide_turns(cands, chosen, timing)
    limit = max(max_keyframes or ref.num_frames, len(chosen))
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
        err = _frame_errors(ref, out, keyed)
        if err.max() <= 1.0 or len(chosen) >= limit:
            return kfs, _fit_note(ref, out, keyed, len(kfs), max_keyframes)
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
            return kfs, _fit_note(ref, out, keyed, len(kfs), max_keyframes)


def _fit_note(
    ref: Reference, out: Reference, keyed: np.ndarray, n: int, max_keyframes: int | None
) -> str | None:
    """What the ``n`` keyframes miss of ``ref``, when more than the tolerances; else None."""
    errors = _errors(ref, out, keyed)
    worst = {k: float(v.max()) for k, v in errors.items() if v.max() > 1.0}
    if not worst:
        return None
    units = {
        "base position": (TOLERANCE_M * 1000.0, "mm"),
        "end effector": (TOLERANCE_M * 1000.0, "mm"),
        "base rotation": (TOLERANCE_RAD, "rad"),
        "joint angle": (TOLERANCE_RAD, "rad"),
        "wheel speed": (TOLERANCE_WHEEL, "rad/s"),
    }
    off = ", ".join(f"{k} {v * units[k][0]:.3g} {units[k][1]}" for k, v in worst.items())
    why = ""
    if max_keyframes:
        why = f" (at most {max_keyframes} asked for"
        why += "; more keep each turn under 180 deg)" if n > max_keyframes else ")"
    return (
        f"{ref.skill} opened as {n} keyframes{why}: they miss the original by up to {off}; "
        "allow more keyframes (--max-keyframes) for a closer copy"
    )


def session_from_reference(cls, ref: Reference, *, max_keyframes: int | None = None, **kwargs):
    """Build a ``KeyframeSession`` (class ``cls``) reproducing ``ref``."""
    spec = load_robot(ref.robot)
    meta = ref.meta
    stored = meta.get("keyframes") if meta.get("generator") == "keyframe" else None
    offset = (0.0, 0.0, 0.0)
    if ref.cyclic:
        d, dyaw = ref.cycle_offset
        offset = (float(d[0]), float(d[1]), _counted_yaw_offset(ref, float(dyaw)))
    if stored:
        offset = tuple(meta.get("cycle_offset", offset))
    timing = Timing(ref.duration_s, ref.cyclic, ref.aerial, offset)
    note = None
    if stored:
        kfs = [Keyframe.from_dict(d) for d in stored]
    else:
        kfs, note = keyframes_from_reference(spec, ref, timing, max_keyframes)
    args = {
        "duration_s": timing.duration_s,
        "cyclic": timing.cyclic,
        "aerial": timing.aerial,
        "cycle_offset": timing.cycle_offset,
        "keyframes": kfs,
        # a reference made here follows its own frames setting; any other keeps its frames
        "frames": meta.get("frames") if stored else ref.num_frames,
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
    session = cls(spec, **args)
    session.open_note = "; ".join(n for n in (session.open_note, note) if n) or None
    return session
