"""Turns between consecutive keyframes: does the interpolation turn the base the way the
keyframes' angles say?

The base orientation is interpolated by slerp between consecutive keyframes' quaternions,
along the shorter arc (see :mod:`reference_gen.keyframes.interpolation`), so the roll / pitch /
yaw of a keyframe fix its orientation only. How the base was meant to get from one keyframe to
the next is read from how the angles are written:

* Angles within their usual ranges (roll and yaw in [-pi, pi], pitch in [-pi/2, pi/2], the
  way a rotation's angles are reported) are orientations: the base takes the shorter way
  between two of them, as slerp does (yaw 3.0 -> -3.0 is a 16 deg turn across +-pi). Only a
  half turn is ambiguous.
* An angle past its range counts turns (a flip's pitch past pi, a spin's yaw past pi, a cycle
  offset's yaw of 2 pi): consecutive keyframes must then turn the base by less than 180 deg as
  the angles count (:func:`euler_turn`), else slerp turns it the other way or not at all
  (pitch 0 -> 2 pi is the same orientation twice).

Cyclic motions have the same rule across the wrap, from the last keyframe to the first one
cycle later (turned by the cycle offset's yaw). An edit that makes a gap the interpolation
does not follow is refused, naming fixes that work (:func:`check_edit`). An opened file is
never refused (:func:`open_turns`): a gap is re-expressed as the same orientations where that
makes the angles count the turn the interpolation makes, and is otherwise kept with a note.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from reference_gen.keyframes.interpolation import quat_from_rpy
from reference_gen.keyframes.keyframe import Keyframe
from reference_gen.keyframes.tracks import Timing

MAX_TURN_RAD = np.pi - 0.01
"""Consecutive keyframes must turn the base by less than this (slerp takes the shorter arc)."""
_TURN_SAMPLES = 64
_RANGE = np.array([np.pi, np.pi / 2, np.pi])
"""The usual range of roll, pitch and yaw: [-x, x]."""
_RANGE_TOL = 1e-9
_SAME_ORIENTATION_RAD = np.radians(1.0)
"""Keyframes closer than this are the same orientation (re-expressing one as the other is
no fix for a full turn)."""
_MAX_LISTED = 3
"""Keyframes to add whose angles a message lists."""


def euler_turn(a: np.ndarray, b: np.ndarray) -> float:
    """How far (rad) the base turns from roll / pitch / yaw ``a`` to ``b`` with each angle
    counting linearly: the length of that path of rotations.

    The base's angular speed along it is ``sqrt(r'^2 + p'^2 + y'^2 - 2 r' y' sin(pitch))``
    (R = Rz(yaw) Ry(pitch) Rx(roll)); below pi, slerp's shorter arc turns the same way.
    """
    d = np.asarray(b, dtype=float) - np.asarray(a, dtype=float)
    t = (np.arange(_TURN_SAMPLES) + 0.5) / _TURN_SAMPLES
    pitch = float(np.asarray(a, dtype=float)[1]) + t * d[1]
    rate2 = float(d @ d) - 2.0 * d[0] * d[2] * np.sin(pitch)
    return float(np.mean(np.sqrt(np.maximum(rate2, 0.0))))


def slerp_turn(a: np.ndarray, b: np.ndarray) -> float:
    """The angle (rad, 0 to pi) slerp turns the base from roll / pitch / yaw ``a`` to ``b``:
    the shorter arc between the two orientations."""
    dot = abs(float(np.dot(quat_from_rpy(a), quat_from_rpy(b))))
    return 2.0 * math.acos(min(dot, 1.0))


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
        if best is None or d < best_d:  # a NaN angle gives NaN back, never None
            best, best_d = cand, d
    return best


def is_orientation(rpy: np.ndarray) -> bool:
    """True when every angle is within its usual range (it states an orientation, not a
    count of turns)."""
    return bool((np.abs(np.asarray(rpy, dtype=float)) <= _RANGE + _RANGE_TOL).all())


def follows(start: np.ndarray, end: np.ndarray) -> bool:
    """Does slerp turn the base from ``start`` to ``end`` (roll / pitch / yaw) the way the
    angles say: less than half a turn as they count, or, both being orientations, less
    than half a turn the shorter way?"""
    if euler_turn(start, end) < MAX_TURN_RAD:
        return True
    return is_orientation(start) and is_orientation(end) and slerp_turn(start, end) < MAX_TURN_RAD


@dataclass(frozen=True)
class Gap:
    """Two consecutive keyframes (cyclic: the last and the first one cycle later)."""

    first: int
    second: int
    start: np.ndarray
    """Roll / pitch / yaw of keyframe ``first``."""
    end: np.ndarray
    """Roll / pitch / yaw of keyframe ``second``; across the wrap turned by the cycle's yaw."""
    wrap: bool

    @property
    def key(self) -> tuple[float, ...]:
        """The two orientations as written (a gap an edit did not touch has the same key)."""
        return (*self.start.tolist(), *self.end.tolist())


def gaps(keyframes: Sequence[Keyframe], timing: Timing) -> list[Gap]:
    """Every pair of consecutive keyframes, the wrap of a cyclic motion last."""
    n = len(keyframes)
    out = [
        Gap(i, i + 1, keyframes[i].base_rpy, keyframes[i + 1].base_rpy, False) for i in range(n - 1)
    ]
    if timing.cyclic and n:
        end = keyframes[0].base_rpy + np.array([0.0, 0.0, timing.cycle_offset[2]])
        out.append(Gap(n - 1, 0, keyframes[-1].base_rpy, end, True))
    return out


def unfollowed(keyframes: Sequence[Keyframe], timing: Timing) -> list[Gap]:
    """The gaps the interpolation does not turn the way the angles say (see :func:`follows`)."""
    return [g for g in gaps(keyframes, timing) if not follows(g.start, g.end)]


def check_edit(
    before: tuple[Sequence[Keyframe], Timing], keyframes: Sequence[Keyframe], timing: Timing
) -> None:
    """Refuse an edit from ``before`` (keyframes, timing) to ``keyframes`` and ``timing`` that
    makes a gap the interpolation does not turn the way the angles say; a gap the edit left as
    it was passes (an opened motion may keep one, see :func:`open_turns`).

    Raises:
        ValueError: naming both keyframes, the two turns, and the fixes with which the edit
            would pass (each checked).
    """
    allowed = {g.key for g in unfollowed(*before)}

    def passes(kfs: Sequence[Keyframe], t: Timing) -> bool:
        return all(g.key in allowed for g in unfollowed(kfs, t))

    for gap in unfollowed(keyframes, timing):
        if gap.key not in allowed:
            fixes = _fixes(gap, list(keyframes), timing, before, passes)
            raise ValueError(_refusal(gap, keyframes) + ": " + " or ".join(fixes))


def open_turns(
    keyframes: Sequence[Keyframe], timing: Timing
) -> tuple[list[Keyframe], Timing, list[str]]:
    """The keyframes and timing of an opened motion with each gap that the interpolation does
    not follow re-expressed as the same orientations (a keyframe's angles nearest its
    predecessor's; across the wrap, the cycle offset's yaw by whole turns) where that makes the
    angles count the turn the interpolation makes, and one note per gap changed or kept.

    The motion is unchanged: the orientations are the same, and slerp only sees those.
    """
    kfs = list(keyframes)
    notes = []
    for j in range(1, len(kfs)):
        start, end = kfs[j - 1].base_rpy, kfs[j].base_rpy
        if follows(start, end):
            continue
        same = nearest_euler(end, start)
        if euler_turn(start, same) < MAX_TURN_RAD:
            kfs[j] = kfs[j].replace(base_rpy=same)
            notes.append(
                f"keyframe {j}'s roll / pitch / yaw {_angles(end)} opened as {_angles(same)}, "
                f"the same orientation, turning {_deg(slerp_turn(start, end))} from keyframe "
                f"{j - 1} as interpolated (the angles counted {_deg(euler_turn(start, end))})"
            )
        else:
            notes.append(_kept(Gap(j - 1, j, start, end, False), kfs))
    wrap = gaps(kfs, timing)[-1] if timing.cyclic else None
    if wrap is not None and not follows(wrap.start, wrap.end):
        offset = _looping_offset(wrap, timing)
        if offset is not None:
            notes.append(
                f"the cycle offset's yaw {timing.cycle_offset[2]:.4f} opened as {offset:.4f} "
                f"rad, the same loop, turning {_deg(slerp_turn(wrap.start, wrap.end))} from "
                "the last keyframe to the first as interpolated"
            )
            x, y, _ = timing.cycle_offset
            timing = replace(timing, cycle_offset=(x, y, offset))
        else:
            notes.append(_kept(wrap, kfs))
    return kfs, timing, notes


def _looping_offset(wrap: Gap, timing: Timing) -> float | None:
    """The cycle offset's yaw, by whole turns the same loop, with which the angles across the
    wrap count the turn the interpolation makes; None when none does."""
    turns = round((wrap.start[2] - wrap.end[2]) / (2.0 * np.pi))
    if turns == 0:
        return None
    end = wrap.end + np.array([0.0, 0.0, 2.0 * np.pi * turns])
    if euler_turn(wrap.start, end) >= MAX_TURN_RAD:
        return None
    return timing.cycle_offset[2] + 2.0 * np.pi * turns


def _kept(gap: Gap, keyframes: Sequence[Keyframe]) -> str:
    counted, slerped = euler_turn(gap.start, gap.end), slerp_turn(gap.start, gap.end)
    if slerped >= MAX_TURN_RAD:
        turn = f"half a turn ({_deg(slerped)}), which the interpolation may take either way round"
    else:
        turn = f"{_deg(counted)} as the angles count but {_deg(slerped)} as interpolated"
    return (
        f"{_between(gap, keyframes)} turn the base by {turn}: opened as it was (add a "
        "keyframe between them to choose the way)"
    )


def _refusal(gap: Gap, keyframes: Sequence[Keyframe]) -> str:
    slerped = slerp_turn(gap.start, gap.end)
    head = (
        f"{_between(gap, keyframes)} turn the base by {_deg(euler_turn(gap.start, gap.end))} "
        f"as the angles count (roll / pitch / yaw {_angles(gap.start)} -> {_angles(gap.end)} "
        "rad), but the orientation is interpolated along the shorter arc"
    )
    if slerped < _SAME_ORIENTATION_RAD:
        return head + ", and they are the same orientation, so the base would not turn"
    if slerped >= MAX_TURN_RAD:
        return head + ", and a half turn can go either way round"
    return head + f", a {_deg(slerped)} turn"


def _fixes(
    gap: Gap,
    kfs: list[Keyframe],
    timing: Timing,
    before: tuple[Sequence[Keyframe], Timing],
    passes: Callable[[Sequence[Keyframe], Timing], bool],
) -> list[str]:
    """The fixes of ``gap`` (made by an edit from ``before``) with which the edit passes: the
    same orientations written otherwise, then keyframes between the two."""
    out = []
    if slerp_turn(gap.start, gap.end) >= _SAME_ORIENTATION_RAD:
        out += _same_orientation_fixes(gap, kfs, timing, before, passes)
        if gap.wrap:
            out += _same_loop_fixes(gap, kfs, timing, before, passes)
    out.append(_split_fix(gap))
    return out


def _same_orientation_fixes(
    gap: Gap,
    kfs: list[Keyframe],
    timing: Timing,
    before: tuple[Sequence[Keyframe], Timing],
    passes: Callable[[Sequence[Keyframe], Timing], bool],
) -> list[str]:
    """Either keyframe's angles rewritten as the same orientation nearest the other's. One the
    edit did not touch must pass rewritten before the edit, too (it is rewritten first)."""
    turn = np.array([0.0, 0.0, timing.cycle_offset[2] if gap.wrap else 0.0])
    out = []
    for index, rpy in (
        (gap.second, nearest_euler(gap.end, gap.start) - turn),
        (gap.first, nearest_euler(gap.start, gap.end)),
    ):
        old = kfs[index]
        if np.allclose(rpy, old.base_rpy):
            continue
        new = old.replace(base_rpy=rpy)
        ok = passes([new if k is old else k for k in kfs], timing)
        if any(k is old for k in before[0]):
            ok = ok and passes([new if k is old else k for k in before[0]], before[1])
        if ok:
            out.append(
                f"set keyframe {index}'s roll / pitch / yaw to {_angles(rpy)} rad (the same "
                f"orientation: a {_deg(slerp_turn(gap.start, gap.end))} turn)"
            )
    return out


def _same_loop_fixes(
    gap: Gap,
    kfs: list[Keyframe],
    timing: Timing,
    before: tuple[Sequence[Keyframe], Timing],
    passes: Callable[[Sequence[Keyframe], Timing], bool],
) -> list[str]:
    """The cycle offset's yaw by whole turns (the same loop), set instead when the edit set
    it, else set first (so it must pass before the edit, too)."""
    offset = _looping_offset(gap, timing)
    if offset is None:
        return []
    x, y, _ = timing.cycle_offset
    ok = passes(kfs, replace(timing, cycle_offset=(x, y, offset)))
    edited = before[1].cycle_offset != timing.cycle_offset
    if not edited:
        bx, by, _ = before[1].cycle_offset
        ok = ok and passes(before[0], replace(before[1], cycle_offset=(bx, by, offset)))
    if not ok:
        return []
    return [
        f"set the cycle offset's yaw to {_yaw_text(offset)} {'instead' if edited else 'first'} "
        f"(the same loop: a {_deg(slerp_turn(gap.start, gap.end))} turn)"
    ]


def _yaw_text(yaw: float) -> str:
    """``yaw`` in rad, named as whole turns where it is some (``2 pi (6.2832 rad)``)."""
    halves = yaw / np.pi
    n = round(halves)
    if n == 0 or abs(halves - n) > 1e-6:
        return f"{yaw:.4f} rad"
    return f"{'' if n == 1 else '-' if n == -1 else n} pi ({yaw:.4f} rad)".lstrip()


def _split_fix(gap: Gap) -> str:
    """Keyframes between the two, evenly spaced in angle, so each step is under half a turn."""
    counted = euler_turn(gap.start, gap.end)
    steps = _even_steps(gap.start, gap.end)
    where = "before the cycle ends " if gap.wrap else ""
    n = len(steps) - 2
    if n == 1:
        return (
            f"add a keyframe between them {where}at roll / pitch / yaw {_angles(steps[1])} rad "
            f"(to turn {_deg(counted)})"
        )
    listed = ", ".join(_angles(s) for s in steps[1:-1])
    at = f"at roll / pitch / yaw {listed} rad" if n <= _MAX_LISTED else "evenly spaced in angle"
    return f"add {n} keyframes between them {where}{at} (to turn {_deg(counted)})"


def _even_steps(start: np.ndarray, end: np.ndarray) -> list[np.ndarray]:
    """``start``, the fewest angles evenly between, and ``end``, each step under half a turn
    as the angles count."""
    n = max(1, math.ceil(euler_turn(start, end) / MAX_TURN_RAD) - 1)
    while True:
        steps = [start + (end - start) * k / (n + 1) for k in range(n + 2)]
        if all(euler_turn(a, b) < MAX_TURN_RAD for a, b in itertools.pairwise(steps)):
            return steps
        n += 1


def _between(gap: Gap, keyframes: Sequence[Keyframe]) -> str:
    a, b = keyframes[gap.first], keyframes[gap.second]
    later = " one cycle later (with the cycle's yaw offset)" if gap.wrap else ""
    return (
        f"keyframes {gap.first} (phase {a.phase:.3f}) and {gap.second} (phase {b.phase:.3f}){later}"
    )


def _angles(rpy: np.ndarray) -> str:
    return "(" + ", ".join(f"{v:+.2f}" for v in rpy) + ")"


def _deg(rad: float) -> str:
    return f"{np.degrees(rad):.0f} deg"
