"""`KeyframeSession`: author or edit a reference by posing the robot at a few keyframes.

>>> from reference_gen.keyframes import KeyframeSession
>>> s = KeyframeSession("go2w", duration_s=0.5, cyclic=True)
>>> i = s.add_keyframe(0.5)                    # a copy of the pose there
>>> s.set_foot(i, "FL", (0.19, 0.14, -0.30))   # base frame, solved by the leg IK
>>> report = s.check("C4")                     # the unit tests of generated references
>>> path = s.save("MyTrot")                    # -> MimicGo2W-MyTrot-v0 (in $MIMIC_HOME)

Every edit goes through this class (the browser editor only calls it), is checked at once
(an unreachable foot target raises :class:`UnreachableTargetError` naming the leg and the
distance; nothing is clamped) and can be undone. The session is thread-safe: one lock guards
every operation, so several browser clients can edit one session.
"""

from __future__ import annotations

import threading
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from mimic_envs.references import InvalidReferenceError, Reference
from mimic_envs.references import save as save_reference
from mimic_envs.robots import RobotSpec
from mimic_envs.robots import load as load_robot
from reference_gen.keyframes.continuity import continuity_error, require_continuous
from reference_gen.keyframes.edit_history import EditHistory
from reference_gen.keyframes.keyframe import Keyframe
from reference_gen.keyframes.keyframe_edits import KeyframeEdits
from reference_gen.keyframes.pose_edits import (
    MIN_GAP,
    check_phases,
    inserted_keyframe,
    standing_keyframe,
)
from reference_gen.keyframes.program import to_program
from reference_gen.keyframes.session_file import (
    DEFAULT_SKILL,
    read_session,
    session_from_dict,
    session_to_dict,
    write_session,
)
from reference_gen.keyframes.simplify import load_motion, session_from_reference
from reference_gen.keyframes.solve import UnreachableTargetError, solve_legs
from reference_gen.keyframes.tracks import (
    Pose,
    Timing,
    build_reference,
    sample_pose,
)
from reference_gen.keyframes.turns import check_edit, open_turns
from reference_gen.keyframes.verdict import failing_save_warning
from reference_gen.validation.executor import default_frames, warn_if_coarse
from reference_gen.validation.report import ProgramError, UnitTestReport
from reference_gen.validation.unit_tests import DEFAULT_CONFIG, run_unit_tests

GENERATOR = "keyframe"
"""``meta["generator"]`` of references saved from a session."""


class KeyframeSession(KeyframeEdits):
    """A keyframed motion of one robot under edit.

    Args:
        robot: ``"go2"``, ``"go2w"`` or a spec.
        duration_s: seconds for phase 0 -> 1.
        cyclic: the motion repeats (keyframe phases in [0, 1); phase 1 is phase 0 again,
            shifted by ``cycle_offset``).
        aerial: the motion has flight phases.
        cycle_offset: cyclic motions: (x, y, yaw) displacement of the base per cycle.
        keyframes: initial keyframes; default one standing keyframe at phase 0. They are
            opened, never refused for their turns: a gap the interpolation does not turn the
            way the angles say is re-expressed as the same orientations where that fixes it,
            else kept (see :mod:`reference_gen.keyframes.turns`); ``open_note`` says which.
        frames: number of frames of :meth:`to_reference` and :meth:`save`; default None: one
            per 50 Hz control step, at least 150, following the duration (the executor's
            :func:`~reference_gen.validation.executor.default_frames`, as ``mimic check``).
        skill: default skill name of :meth:`save` (default :data:`DEFAULT_SKILL`).
        editing_time_s: editing time already spent (a reopened session).

    Attributes:
        open_note: one line set when the motion opened with a change or a caveat: turns
            re-expressed or kept (above), a reference its keyframes reproduce only coarsely
            (``max_keyframes``: by how much), a session file's duration raised to the
            shortest reference; else None.
    """

    def __init__(
        self,
        robot: str | RobotSpec = "go2w",
        *,
        duration_s: float = 1.0,
        cyclic: bool = False,
        aerial: bool = False,
        cycle_offset: Sequence[float] = (0.0, 0.0, 0.0),
        keyframes: Sequence[Keyframe] | None = None,
        frames: int | None = None,
        skill: str = DEFAULT_SKILL,
        editing_time_s: float = 0.0,
    ) -> None:
        self.spec = robot if isinstance(robot, RobotSpec) else load_robot(robot)
        self._lock = threading.RLock()
        self._timing = Timing(duration_s, bool(cyclic), bool(aerial), tuple(cycle_offset))
        kfs = list(keyframes) if keyframes else [self.standing_keyframe(0.0)]
        kfs = sorted(kfs, key=lambda k: k.phase)
        check_phases(kfs, self._timing)
        kfs, self._timing, notes = open_turns(kfs, self._timing)
        self._keyframes: list[Keyframe] = kfs
        self.frames = frames
        self.skill = skill
        self.open_note: str | None = "; ".join(notes) or None
        self._history = EditHistory(editing_time_s)
        self._listeners: list = []

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_reference(cls, ref: Reference, **kwargs) -> KeyframeSession:
        """A session reproducing ``ref``: its stored keyframes when it was made with this tool,
        else keyframes picked from its frames (see :func:`keyframes_from_reference`)."""
        return session_from_reference(cls, ref, **kwargs)

    @classmethod
    def from_file(cls, path: str | Path, robot: str | None = None, **kwargs) -> KeyframeSession:
        """A session from a reference ``.npz``, a session ``.json`` (see :meth:`save_session`)
        or a trajectory program ``.py`` (executed in the sandbox; ``robot`` is then required).

        Raises:
            FileNotFoundError, InvalidReferenceError, ValueError: with a message naming the
                file and what is wrong.
        """
        if Path(path).suffix == ".json" and Path(path).is_file():
            return read_session(cls, path)
        return cls.from_reference(load_motion(path, robot), **kwargs)

    def standing_keyframe(self, phase: float) -> Keyframe:
        """The robot standing on flat ground in its default pose."""
        return standing_keyframe(self.spec, phase)

    # ------------------------------------------------------------------ reading
    @property
    def keyframes(self) -> tuple[Keyframe, ...]:
        """The keyframes, sorted by phase."""
        with self._lock:
            return tuple(self._keyframes)

    @property
    def frames(self) -> int:
        """Frames of :meth:`to_reference` and :meth:`save` (set None to follow the duration)."""
        return self._frames or default_frames(self._timing.duration_s, self.spec)

    @frames.setter
    def frames(self, frames: int | None) -> None:
        if frames is not None and int(frames) < 2:
            raise ValueError(f"frames must be >= 2 (or None: one per control step), got {frames}")
        self._frames = None if frames is None else int(frames)

    @property
    def fixed_frames(self) -> int | None:
        """The frames set explicitly, or None when they follow the duration."""
        return self._frames

    @property
    def timing(self) -> Timing:
        """Duration, cyclic, aerial and the cycle offset."""
        return self._timing

    @property
    def duration_s(self) -> float:
        return self._timing.duration_s

    @property
    def cyclic(self) -> bool:
        return self._timing.cyclic

    @property
    def aerial(self) -> bool:
        return self._timing.aerial

    @property
    def editing_time_s(self) -> float:
        """Seconds spent editing so far (gaps between edits capped at
        :data:`~.edit_history.IDLE_CAP_S`)."""
        with self._lock:
            return self._history.editing_time_s

    def index_at(self, phase: float, tol: float = MIN_GAP) -> int | None:
        """Index of the keyframe at ``phase``, or None."""
        for i, k in enumerate(self.keyframes):
            if abs(k.phase - phase) <= tol:
                return i
        return None

    def sample(self, phases: np.ndarray | float) -> Pose:
        """Interpolated base pose and base-frame foot targets at ``phases``."""
        with self._lock:
            return sample_pose(self._keyframes, self._timing, np.asarray(phases, dtype=float))

    def joint_pos(self, index: int) -> np.ndarray:
        """Leg joint angles (12,) of keyframe ``index`` (its direct angles, else IK)."""
        k = self.keyframes[index]
        if k.joint_pos is not None:
            return np.array(k.joint_pos)
        return solve_legs(self.spec, k.feet[None], np.array([k.phase]))[0]

    # ------------------------------------------------------------------ editing
    def add_listener(self, fn) -> None:
        """Call ``fn()`` after every change (the editor redraws on it)."""
        self._listeners.append(fn)

    def _commit(
        self,
        keyframes: list[Keyframe],
        timing: Timing | None = None,
        group: object = None,
        *,
        opened: bool = False,
        before: tuple | None = None,
    ) -> None:
        """Apply an edit. Consecutive edits of the same ``group`` (not None: one drag of a
        slider or gizmo) within :data:`~.edit_history.GROUP_S` seconds are one step of the undo
        history.

        An edit may not make a gap between keyframes that the interpolation does not turn the
        way the angles say (gaps it leaves as they were pass); ``opened``: the keyframes come
        from an opened motion, whose turns were settled when it opened. ``before``: the state
        undo returns to, when it is not the current one (:meth:`replace_with`).
        """
        with self._lock:
            keyframes = sorted(keyframes, key=lambda k: k.phase)
            check_phases(keyframes, timing or self._timing)
            if not opened:
                check_edit((self._keyframes, self._timing), keyframes, timing or self._timing)
            self._history.record(before or (list(self._keyframes), self._timing, None), group)
            self._keyframes = keyframes
            if timing is not None:
                self._timing = timing
        for fn in list(self._listeners):
            fn()

    def _get(self, index: int) -> Keyframe:
        n = len(self._keyframes)
        if not -n <= index < n:
            raise IndexError(f"no keyframe {index}; the session has {n} (0..{n - 1})")
        return self._keyframes[index]

    def _replace(self, index: int, kf: Keyframe, group: object = None) -> int:
        with self._lock:
            kfs = list(self._keyframes)
            kfs[index] = kf
            self._commit(kfs, group=group)
            return self._keyframes.index(kf)

    def add_keyframe(self, phase: float, keyframe: Keyframe | None = None) -> int:
        """Insert a keyframe at ``phase``: ``keyframe`` moved there, or the interpolated pose
        at that phase (its feet solved by IK). Returns its index."""
        with self._lock:
            if keyframe is None:
                keyframe = inserted_keyframe(
                    self._keyframes, self._timing, phase, self.sample(phase)
                )
            kf = keyframe.replace(phase=float(phase))
            self._commit([*self._keyframes, kf])
            return self._keyframes.index(kf)

    def delete_keyframe(self, index: int) -> None:
        """Remove keyframe ``index`` (not the last one left)."""
        with self._lock:
            self._get(index)
            kfs = list(self._keyframes)
            del kfs[index]
            self._commit(kfs)

    def move_keyframe(self, index: int, phase: float) -> int:
        """Move keyframe ``index`` to ``phase``; returns its new index."""
        with self._lock:
            return self._replace(index, self._get(index).replace(phase=float(phase)))

    def duplicate_keyframe(self, index: int, phase: float) -> int:
        """Copy keyframe ``index`` to ``phase``; returns the copy's index."""
        with self._lock:
            return self.add_keyframe(phase, self._get(index))

    def set_timing(
        self,
        *,
        duration_s: float | None = None,
        cyclic: bool | None = None,
        aerial: bool | None = None,
        cycle_offset: Sequence[float] | None = None,
    ) -> None:
        """Change the duration, cyclic / aerial flags or the per-cycle base offset."""
        with self._lock:
            t = self._timing
            new = Timing(
                t.duration_s if duration_s is None else duration_s,
                t.cyclic if cyclic is None else bool(cyclic),
                t.aerial if aerial is None else bool(aerial),
                t.cycle_offset if cycle_offset is None else tuple(cycle_offset),
            )
            self._commit(list(self._keyframes), new)

    def undo(self) -> bool:
        """Undo the last edit; False when there is nothing to undo."""
        return self._step("undo")

    def redo(self) -> bool:
        """Redo the last undone edit; False when there is nothing to redo."""
        return self._step("redo")

    def _step(self, direction: str) -> bool:
        # a history state is (keyframes, timing, names): names (skill, frames, open note) only
        # where a Load replaced them (:meth:`replace_with`), so that undoing any other edit
        # leaves the name a later save gave the session
        with self._lock:
            top = self._history.peek(direction)
            names = None if top is None or top[2] is None else self._names()
            move = self._history.undo if direction == "undo" else self._history.redo
            state = move((list(self._keyframes), self._timing, names))
            if state is None:
                return False
            self._keyframes, self._timing, names = state
            if names is not None:
                self.skill, self._frames, self.open_note = names
        for fn in list(self._listeners):
            fn()
        return True

    # ------------------------------------------------------------------ output
    def to_reference(self, frames: int | None = None, skill: str | None = None) -> Reference:
        """The motion as a :class:`Reference` of ``frames`` frames (default ``self.frames``).

        Raises:
            UnreachableTargetError: a foot target between keyframes is out of reach.
        """
        return self._reference_of(*self.snapshot(), frames, skill)

    def _reference_of(
        self, kfs: Sequence[Keyframe], timing: Timing, frames: int | None, skill: str | None
    ) -> Reference:
        meta = {
            "generator": GENERATOR,
            "prompt": "",
            "num_keyframes": len(kfs),
            "editing_time_s": round(self.editing_time_s, 1),
            "keyframes": [k.to_dict() for k in kfs],
            "cycle_offset": list(timing.cycle_offset),
            "frames": self._frames,  # None: one per control step (follows the duration)
        }
        return build_reference(
            self.spec,
            kfs,
            timing,
            int(frames or self.frames),
            skill=skill or self.skill,
            meta=meta,
        )

    def check(self, config: str = DEFAULT_CONFIG, frames: int | None = None) -> UnitTestReport:
        """Run the unit tests of ``config`` (C0-C7) on the motion, as for generated references
        (C5 adds LLM-proposed skill tests to C4's; none are proposed here, so it runs C4's).

        Never raises for a motion it cannot make (an unreachable target, values that overflow
        the reference's checks): the report then carries it as ``error``. A motion that
        :meth:`save` would refuse (a jump between frames, a cyclic one that does not close)
        fails with that ``error`` too, score 0, and keeps its reference and tests (the editor
        still draws it).
        """
        kfs, timing = self.snapshot()
        try:
            ref = self._reference_of(kfs, timing, frames, None)
        except UnreachableTargetError as exc:
            err = ProgramError(kind="unreachable", message=str(exc), function="keyframes")
            return UnitTestReport(passed=False, score=0.0, config=config, error=err)
        except InvalidReferenceError as exc:
            err = ProgramError(kind="non_finite", message=str(exc), function="keyframes")
            return UnitTestReport(passed=False, score=0.0, config=config, error=err)
        report = run_unit_tests(ref, config, spec=self.spec)
        shape = continuity_error(self.spec, ref, kfs, timing)
        if shape is not None:
            report.passed, report.score, report.error = False, 0.0, shape
        return report

    def save(
        self,
        skill: str | None = None,
        *,
        overwrite: bool = False,
        folder: str | Path | None = None,
        config: str = DEFAULT_CONFIG,
    ) -> Path:
        """Save the motion into the registry as ``<robot>/<Skill>.npz`` (env id
        ``Mimic<Robot>-<Skill>-v0``), with its unit-test report and the keyframes in ``meta``
        (generator ``"keyframe"``, ``num_keyframes``, ``editing_time_s``).

        A motion that fails the unit tests of ``config`` is saved all the same (your work is
        never lost; ``mimic list`` marks it FAIL), with a one-line ``UserWarning`` naming the
        failing tests: ``mimic check --save`` would refuse such a motion.
        A session whose :attr:`frames` sample the motion more coarsely than the envs' control
        step warns as ``check_program`` does (one line, the frames to use) and saves.

        Raises:
            ReferenceExistsError: the skill exists and ``overwrite`` is False.
            UnreachableTargetError: a foot target is out of reach.
            MotionRefusedError: the motion jumps between frames, or is cyclic and does not
                close (the executor's checks of generated programs); nothing is written. The
                message names the field, the keyframes and the fix.
        """
        path, report = self.save_with_report(
            skill, overwrite=overwrite, folder=folder, config=config
        )
        if self._frames is not None:  # the default follows the duration: never too coarse
            warn_if_coarse(self._frames, self._timing.duration_s, self.spec)
        if not report.passed:
            warnings.warn(failing_save_warning(path, report), UserWarning, stacklevel=2)
        return path

    def save_with_report(
        self,
        skill: str | None = None,
        *,
        overwrite: bool = False,
        folder: str | Path | None = None,
        config: str = DEFAULT_CONFIG,
    ) -> tuple[Path, UnitTestReport]:
        """:meth:`save` without its warning: the saved path and the unit-test report it was
        saved with, for a caller that shows a failing verdict itself (the browser editor).
        The session's :attr:`skill` becomes the name saved under (no listener is called:
        the motion did not change; the editor autosaves the new name itself).

        Raises:
            As :meth:`save`.
        """
        skill = skill or self.skill
        kfs, timing = self.snapshot()
        ref = self._reference_of(kfs, timing, None, skill)
        require_continuous("not saved", self.spec, ref, kfs, timing)
        report = run_unit_tests(ref, config, spec=self.spec)
        ref = ref.with_meta(unit_tests=report.to_dict())
        path = save_reference(ref, overwrite=overwrite, folder=folder)
        self.skill = skill
        return path, report

    def to_program(self) -> str:
        """A trajectory program reproducing this motion (for ``mimic check`` and the LLM
        repair loop); see :func:`reference_gen.keyframes.program.to_program`.

        Check it at the session's frame count, ``mimic check PATH --frames N`` with ``N`` =
        :attr:`frames` (the program's header names it): ``mimic check`` samples one frame per
        control step (at least 150) unless told, like the session, but a session given more
        ``frames`` than that catches jumps between keyframes closer in phase than that spacing,
        which can fall between the default's frames.

        Raises:
            MotionRefusedError: as :meth:`save` (``mimic check PATH --frames N`` would refuse
                the program).
        """
        kfs, timing = self.snapshot()
        ref = self._reference_of(kfs, timing, None, None)
        require_continuous("program not written", self.spec, ref, kfs, timing)
        return to_program(self.spec, self.skill, kfs, timing, ref)

    def to_dict(self) -> dict:
        """The session as JSON-ready data (see :mod:`reference_gen.keyframes.session_file`)."""
        return session_to_dict(self)

    @classmethod
    def from_dict(cls, d: dict, source: str = "<session>") -> KeyframeSession:
        """Inverse of :meth:`to_dict`; ValueError naming ``source`` when malformed."""
        return session_from_dict(cls, d, source)

    def save_session(self, path: str | Path) -> Path:
        """Write the session to a ``.json`` file atomically (the editor's autosave)."""
        return write_session(self, path)

    def replace_with(self, other: KeyframeSession) -> None:
        """Take ``other``'s keyframes, timing, skill name and frame count; the robot must be
        the same. Undo brings back all four."""
        if other.spec.name != self.spec.name:
            raise ValueError(
                f"that motion is for {other.spec.name}, this editor edits {self.spec.name}; "
                f"start the editor with --robot {other.spec.name}"
            )
        kfs, timing = other.snapshot()
        # set before the commit, whose listeners (the editor's verdict and autosave) must see
        # the new motion's name and frame count; not under the lock across the commit: the
        # listeners take the editor's lock, which a redraw holds while it reads the session
        with self._lock:
            names = self._names()
            before = (list(self._keyframes), self._timing, names)  # undo brings all back
            self.skill, self._frames = other.skill, other.fixed_frames
            self.open_note = other.open_note
        try:
            self._commit(list(kfs), timing, opened=True, before=before)
        except BaseException:
            with self._lock:
                self.skill, self._frames, self.open_note = names
            raise

    def _names(self) -> tuple[str, int | None, str | None]:
        return self.skill, self._frames, self.open_note

    def snapshot(self) -> tuple[tuple[Keyframe, ...], Timing]:
        """The keyframes and timing, consistently read together."""
        with self._lock:
            return tuple(self._keyframes), self._timing

    def __repr__(self) -> str:
        t = self._timing
        return (
            f"KeyframeSession(robot={self.spec.name!r}, keyframes={len(self._keyframes)}, "
            f"duration_s={t.duration_s:g}, cyclic={t.cyclic}, aerial={t.aerial})"
        )
