"""The keyframe editor in the browser: a viser scene and panel around one `KeyframeSession`.

Every control calls the session's editing API; the session's change listener redraws the
scene (robot, gizmos, foot trails, failing frames) and re-runs the unit tests. All browser
tabs connected to the server share the one session and see each other's edits.
"""

from __future__ import annotations

import os
import shlex
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mimic_cli.ui.panel import EditorPanel
from mimic_cli.ui.robot_scene import RobotScene, add_ground
from mimic_cli.ui.timeline import Player
from mimic_envs.ground import rotations
from mimic_envs.ground.files import write_text_atomic
from mimic_envs.references import Reference
from mimic_envs.robots import LEGS
from reference_gen.keyframes import KeyframeSession, UnreachableTargetError
from reference_gen.keyframes.simplify import nearest_euler
from reference_gen.keyframes.verdict import failing_frames, failing_tests

EDITED_SINCE = " *(edited since)*"
"""Appended to the file status at the first edit after a file action."""
LEG_COLORS = {"FL": (230, 90, 60), "FR": (60, 160, 90), "RL": (70, 110, 220), "RR": (200, 150, 40)}
FAIL_COLOR = (220, 30, 30)


def check_command(path: Path, session: KeyframeSession) -> str:
    """The ``mimic check`` command line for a program written from ``session``: at the
    session's frame count, since a jump between two close keyframes can fall between the
    frames of ``mimic check``'s default (T + 1 = max(150, round(DURATION / 0.02) + 1): one per
    20 ms control step, at least 150)."""
    robot = session.spec.name
    return f"mimic check {shlex.quote(str(path))} --robot {robot} --frames {session.frames}"


class AutosaveConflictError(FileExistsError):
    """The autosave file on disk is not the one this editor last wrote (or, before its first
    autosave, it exists): another editor or program wrote it, and it is not replaced."""


@dataclass(frozen=True)
class FileVersion:
    """One version of a file on disk: its inode, size and modification time (ns)."""

    inode: int
    size: int
    mtime_ns: int

    @classmethod
    def of(cls, path: Path) -> FileVersion | None:
        """The version of ``path`` now, or None when there is no such file."""
        try:
            st = os.stat(path)
        except FileNotFoundError:
            return None
        return cls(st.st_ino, st.st_size, st.st_mtime_ns)


class AutosaveFile:
    """The session file an editor autosaves to; it never replaces a file it did not write.

    The first write creates the file, failing if it exists; a later one replaces it only
    while it is still the version this object last wrote (after a write, the file on disk is
    checked just before the atomic rename). A file that changed meanwhile (another editor on
    the same path, a session copied there) is kept and the write refused.

    Args:
        path: the ``.json`` file.
        resume: ``path`` is the session being opened: its version now (read before the
            session is) is the one the first write may replace.
    """

    def __init__(self, path: str | Path, *, resume: bool = False) -> None:
        self.path = Path(path)
        self._last = FileVersion.of(self.path) if resume else None
        self.conflict: str | None = None
        """Why autosaving stopped: set by the first conflict, after which nothing is written
        (the file belongs to whoever wrote it; a later write could race them)."""
        # viser runs callbacks on a thread pool: one write at a time, or a second write would
        # compare the file with a version the first has not recorded yet
        self._write_lock = threading.Lock()

    def write(self, session: KeyframeSession) -> Path:
        """Write ``session`` to the file atomically.

        Raises:
            AutosaveConflictError: the file is not the one this object last wrote, now or at
                an earlier write (:attr:`conflict`): no write is tried after a conflict.
            OSError: the write failed.
        """
        with self._write_lock:
            if self.conflict is not None:
                raise AutosaveConflictError(self.conflict)
            try:
                self._write(session)
            except AutosaveConflictError as exc:
                self.conflict = str(exc)
                raise
            return self.path

    def _write(self, session: KeyframeSession) -> None:
        fd, tmp_name = tempfile.mkstemp(
            prefix=f".{self.path.name}.", suffix=".tmp", dir=self.path.parent
        )
        os.close(fd)
        tmp = Path(tmp_name)
        try:
            session.save_session(tmp)
            now = FileVersion.of(self.path)
            if now is None:  # new, or deleted since: nothing to lose, create it exclusively
                self._link_new(tmp)
            elif now != self._last:
                raise AutosaveConflictError(self._conflict())
            else:
                os.replace(tmp, self.path)
        finally:
            tmp.unlink(missing_ok=True)
        self._last = FileVersion.of(self.path)

    def _link_new(self, tmp: Path) -> None:
        try:
            os.link(tmp, self.path)  # atomic, and fails if the file appeared meanwhile
        except FileExistsError:
            raise AutosaveConflictError(self._conflict()) from None

    def _conflict(self) -> str:
        done = "wrote it" if self._last is not None else "started"
        return (
            f"{self.path} changed on disk since this editor {done} (another editor or program "
            "wrote it); it is kept, and this editor autosaves no more: save the motion with "
            "Save to registry or Save as program, or restart with a new --autosave path"
        )


class KeyframeEditor:
    """Serve ``session`` in ``server``'s scene and GUI.

    Args:
        server: a ``viser.ViserServer``.
        session: the session edited.
        loader: turns the panel's Load text (skill name or file path) into a session; its
            errors are shown in the panel.
        ghost_loader: turns a name into a reference to show as a ghost.
        autosave: write the session (``.json``) here after every edit (atomically; never before
            the first edit, so opening the editor does not touch the file). A path must be a
            new file; an :class:`AutosaveFile` with ``resume=True`` may replace the session
            being opened. A file another program wrote meanwhile is never replaced: the
            panel says so instead.

    Raises:
        ValueError: ``autosave`` does not end in ``.json``.
    """

    def __init__(
        self,
        server,
        session: KeyframeSession,
        *,
        loader: Callable[[str], KeyframeSession] | None = None,
        ghost_loader: Callable[[str], Reference] | None = None,
        autosave: Path | AutosaveFile | None = None,
    ) -> None:
        if autosave is not None and not isinstance(autosave, AutosaveFile):
            autosave = AutosaveFile(autosave)
        if autosave is not None and autosave.path.suffix != ".json":
            raise ValueError(
                f"autosave file {autosave.path} must end in .json (a keyframe session)"
            )
        self.server = server
        self.session = session
        self.spec = session.spec
        self.loader = loader
        self.ghost_loader = ghost_loader
        self.autosave = autosave
        self.selected = 0
        self.reference: Reference | None = None
        self.ghost: Reference | None = None
        self._lock = threading.RLock()
        self._syncing = False
        add_ground(server)
        server.initial_camera.position = (1.4, -1.6, 1.0)
        server.initial_camera.look_at = (0.0, 0.0, 0.3)
        self.robot = RobotScene(server, self.spec, "/robot")
        self.ghost_robot = RobotScene(server, self.spec, "/ghost", ghost=True)
        self.ghost_robot.visible = False
        self._trails = None
        self._fails = None
        self._make_gizmos()
        self.panel = EditorPanel(server, self)
        self.player = Player(self.panel.phase, lambda: self.session.duration_s)
        session.add_listener(self._on_change)
        self.refresh()
        if session.open_note:
            self.message(_escape(session.open_note))

    # ----------------------------------------------------------------- gizmos
    def _make_gizmos(self) -> None:
        scene = self.server.scene
        self.base_gizmo = scene.add_transform_controls("/gizmo/base", scale=0.35)
        self.base_gizmo.on_update(self._guard(self._on_base_gizmo))
        self.foot_gizmos = {}
        for leg in LEGS:
            g = scene.add_transform_controls(
                f"/gizmo/{leg}", scale=0.12, disable_rotations=True, depth_test=False
            )
            g.on_update(self._guard(lambda ev, leg=leg: self._on_foot_gizmo(ev, leg)))
            self.foot_gizmos[leg] = g

    def _on_base_gizmo(self, event) -> None:
        if self._syncing:
            return
        k = self.session.keyframes[self.selected]
        rpy = nearest_euler(rotations.quat_to_euler(np.asarray(self.base_gizmo.wxyz)), k.base_rpy)
        pos = np.asarray(self.base_gizmo.position)
        self.session.set_base_pose(self.selected, pos=pos, rpy=rpy, group=("base", self.selected))

    def _on_foot_gizmo(self, event, leg: str) -> None:
        if self._syncing:
            return
        k = self.session.keyframes[self.selected]
        quat = rotations.quat_from_euler(k.base_rpy)
        world = np.asarray(self.foot_gizmos[leg].position, dtype=float)
        local = rotations.quat_rotate_inverse(quat, world - k.base_pos)
        self.session.set_foot(self.selected, leg, local, group=("foot", self.selected, leg))

    # ----------------------------------------------------------------- errors
    def _guard(self, fn: Callable, where: str = "status") -> Callable:
        """Run a callback; show any failure in the panel instead of losing the server.

        ``where``: the panel's message area next to the control (``"status"`` at the top,
        ``"file_status"`` under the file buttons). A user's action clears the message first;
        the updates the server makes itself (a control set back after a failed edit fires its
        callback with no client) leave the message, and where it goes, alone."""

        def wrapped(*args, **kwargs):
            if not _from_server(args):
                self._where = where
                self.message("")
            try:
                return fn(*args, **kwargs)
            except UnreachableTargetError as exc:
                self.message(f"**cannot do that:** {_escape(exc)}")
                self.sync_controls()
            except (ValueError, LookupError, OSError) as exc:
                self.message(f"**error:** {_escape(exc)}")
                self.sync_controls()
            except Exception as exc:  # never take the editor down for one bad event
                self.message(f"**unexpected error** ({type(exc).__name__}): {_escape(exc)}")
                self.sync_controls()

        return wrapped

    def message(self, text: str) -> None:
        """Show ``text`` (markdown) in the message area of the control being used."""
        if hasattr(self, "panel"):
            getattr(self.panel, getattr(self, "_where", "status")).content = text

    # ----------------------------------------------------------------- redraw
    def select(self, index: int) -> None:
        """Make keyframe ``index`` the one the controls edit, and show it."""
        n = len(self.session.keyframes)
        self.selected = max(0, min(int(index), n - 1))
        phase = self.session.keyframes[self.selected].phase
        self.sync_controls()
        with self._sync():
            self.panel.phase.value = round(phase, 4)
        self.show_phase(phase)

    def _on_change(self) -> None:
        """The session changed: redraw, mark the file status as out of date, and autosave."""
        self.refresh()
        self._mark_edited()
        self._autosave()

    def _mark_edited(self) -> None:
        """A file action's message ("saved ...") no longer describes the motion: say so."""
        if not hasattr(self, "panel"):
            return
        status = self.panel.file_status
        if status.content and not status.content.endswith(EDITED_SINCE):
            status.content += EDITED_SINCE

    def _autosave(self) -> None:
        """Write the autosave file; a failure is a message, a conflict also a lasting line
        (no later write is tried, and no other action clears it)."""
        if self.autosave is None:
            return
        try:
            self.autosave.write(self.session)
        except OSError as exc:
            self.message(f"**autosave to `{self.autosave.path}` failed:** {_escape(exc)}")
        if self.autosave.conflict is not None and hasattr(self, "panel"):
            self.panel.autosave_status.content = (
                f"**autosave is off:** {_escape(self.autosave.conflict)}"
            )

    def refresh(self) -> None:
        """Recompute the reference and verdict (for the panel's unit-test config); redraw."""
        with self._lock:
            n = len(self.session.keyframes)
            self.selected = min(self.selected, n - 1)
            config = self.panel.config.value
            report = self.session.check(config)
            self.reference = report.reference
            fails = {}
            if self.reference is not None:
                fails = failing_frames(self.reference, self.spec, config)
            self.panel.show_verdict(report, fails)
            self._draw_trails(fails)
            self.sync_controls()
            self.show_phase(self.panel.phase.value)

    def _draw_trails(self, fails: dict[str, np.ndarray]) -> None:
        ref = self.reference
        show = self.panel.trails.value
        if ref is None:
            return
        segs, cols = [], []
        for k, leg in enumerate(LEGS):
            p = ref.foot_pos[:, k]
            segs.append(np.stack([p[:-1], p[1:]], axis=1))
            cols.append(
                np.broadcast_to(np.array(LEG_COLORS[leg], dtype=np.uint8), (len(p) - 1, 2, 3))
            )
        self._trails = self.server.scene.add_line_segments(
            "/trails", np.concatenate(segs), np.concatenate(cols), thickness=0.006, visible=show
        )
        bad = np.unique(np.concatenate([v for v in fails.values()] or [np.zeros(0, int)]))
        pts = ref.base_pos[bad.astype(int)] if bad.size else np.zeros((1, 3))
        self._fails = self.server.scene.add_point_cloud(
            "/failing_frames",
            pts.astype(np.float32),
            FAIL_COLOR,
            point_size=0.03,
            point_shape="circle",
            visible=bool(bad.size),
        )

    def _sync(self):
        editor = self

        class _Guard:
            def __enter__(self):
                editor._syncing = True

            def __exit__(self, *exc):
                editor._syncing = False

        return _Guard()

    def sync_controls(self) -> None:
        """Put the sliders and gizmos on the selected keyframe's values."""
        if not hasattr(self, "panel"):
            return
        k = self.session.keyframes[self.selected]
        with self._sync():
            self.panel.show_keyframe(self.selected, k, self.session)
            quat = rotations.quat_from_euler(k.base_rpy)
            self.base_gizmo.position = k.base_pos
            self.base_gizmo.wxyz = quat
            for j, leg in enumerate(LEGS):
                self.foot_gizmos[leg].position = k.base_pos + rotations.quat_rotate(quat, k.feet[j])

    def show_phase(self, phase: float) -> None:
        """Pose the robot (and the ghost) at ``phase``: the keyframe itself at a keyframe."""
        idx = self.session.index_at(phase, tol=5e-4)
        if idx is not None and not self.player.playing:
            k = self.session.keyframes[idx]
            try:
                q = self.session.joint_pos(idx)
            except UnreachableTargetError:
                q = self.spec.default_pose
            self.robot.set_state(k.base_pos, rotations.quat_from_euler(k.base_rpy), q)
        elif self.reference is not None:
            f = self.reference.sample(phase)
            self.robot.set_state(f.base_pos, f.base_quat, f.joint_pos)
        if self.ghost is not None and self.ghost_robot.visible:
            g = self.ghost.sample(phase)
            self.ghost_robot.set_state(g.base_pos, g.base_quat, g.joint_pos)
        if hasattr(self, "panel"):
            self.panel.draw_timeline(phase)

    # ----------------------------------------------------------------- file actions
    def save(self, skill: str, overwrite: bool) -> None:
        """Save into the registry, with the verdict of the panel's unit-test config; a motion
        failing it is saved all the same, and the message names the failing tests. With
        ``overwrite`` the message says what was replaced, and the replaced reference's
        generation transcript when saving deleted it. The name saved under becomes the
        session's and is autosaved (a resumed session comes back under it)."""
        from mimic_envs.references import (
            ReferenceExistsError,
            SkillNameCaseError,
            env_id,
            find,
            user_reference_dir,
        )
        from mimic_envs.references.registry import transcript_file

        skill = skill.strip()
        if not skill:
            raise ValueError("type a skill name in the Skill name box to save to the registry")
        config = self.panel.config.value
        robot = self.spec.name
        mine = find(robot, skill, source="user")
        shadowed = find(robot, skill, source="builtin")
        transcript = transcript_file(user_reference_dir() / robot / f"{skill}.npz")
        had_transcript = transcript.is_file()
        named = self.session.skill
        try:
            path, report = self.session.save_with_report(skill, overwrite=overwrite, config=config)
        except SkillNameCaseError:
            raise  # its own message: no Overwrite box helps
        except ReferenceExistsError:
            if mine is None and shadowed is not None:
                raise FileExistsError(
                    f"{robot}/{skill} is a built-in reference; tick Overwrite reference to save "
                    f"yours in its place (`mimic remove {skill} --robot {robot}` brings the "
                    "built-in back), or type another skill name"
                ) from None
            raise FileExistsError(
                f"reference {robot}/{skill} already exists; tick Overwrite reference to "
                "replace it, or type another skill name"
            ) from None
        if self.session.skill != named:
            self._autosave()  # a resumed session comes back under the name saved
        text = f"{'replaced' if mine else 'saved'} `{path}` (unit tests {config}); env id "
        text += f"**{env_id(robot, self.session.skill)}**"
        if shadowed is not None and mine is None:
            text += f" (it shadows the built-in {skill}; "
            text += f"`mimic remove {skill} --robot {robot}` brings it back)"
        if had_transcript and not transcript.exists():
            text += f"; deleted `{transcript.name}` (it described the replaced reference)"
        if not report.passed:
            text += (
                f"; **FAILS {config}:** {failing_tests(report)} "
                "(`mimic check --save` would refuse it)"
            )
        self.message(text)

    def save_program(self, path_text: str, overwrite: bool) -> None:
        """Write the motion as a trajectory program; an existing file only with
        ``overwrite``, never into a folder that does not exist. A relative path is taken from
        the server's working folder; the message names the absolute one."""
        path = Path(path_text.strip()).expanduser().resolve()
        if path.suffix != ".py":
            raise ValueError(f"program file {path} must end in .py")
        if path.is_dir():
            raise ValueError(f"{path} is a folder; give a .py file name")
        if not path.parent.is_dir():
            raise ValueError(f"program file {path}: folder {path.parent} does not exist")
        if path.exists() and not overwrite:
            raise FileExistsError(f"{path} exists; tick Overwrite program file to replace it")
        replaced = path.exists()
        source = self.session.to_program()
        write_text_atomic(path, source)
        verb = "replaced" if replaced else "wrote"
        self.message(f"{verb} `{path}`; check it with `{check_command(path, self.session)}`")

    def load(self, text: str) -> None:
        """Replace the session's motion with the one ``text`` names (undoable)."""
        if self.loader is None or not text.strip():
            raise ValueError("type a skill name or a file path to load")
        other = self.loader(text.strip())
        self.session.replace_with(other)
        with self._sync():
            self.panel.skill.value = self.session.skill
        self.select(0)
        note = f"; {_escape(other.open_note)}" if other.open_note else ""
        self.message(f"loaded **{text.strip()}** ({len(other.keyframes)} keyframes){note}")

    def step_history(self, direction: str) -> None:
        """``"Undo"`` or ``"Redo"``; undoing a Load also brings back its Skill name."""
        before = self.session.skill
        moved = self.session.undo() if direction == "Undo" else self.session.redo()
        if moved and self.session.skill != before:
            with self._sync():
                self.panel.skill.value = self.session.skill

    def set_ghost(self, text: str, show: bool) -> None:
        if show and text.strip():
            if self.ghost_loader is None:
                raise ValueError("no ghost source")
            self.ghost = self.ghost_loader(text.strip())
        self.ghost_robot.visible = bool(show and self.ghost is not None)
        self.show_phase(self.panel.phase.value)

    def close(self) -> None:
        self.player.stop()


def _from_server(args: tuple) -> bool:
    """True for a GUI event the server fired itself (a value set in code: no client)."""
    return bool(args) and hasattr(args[0], "client") and args[0].client is None


def _escape(exc: BaseException | str) -> str:
    """An exception's message (or a text) as markdown text (``<file>`` is not an HTML tag)."""
    text = exc.args[0] if isinstance(exc, KeyError) and exc.args else str(exc)
    return str(text).replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def wait_forever(server, editor) -> None:  # pragma: no cover - interactive
    """Block until Ctrl-C, then stop the server."""
    try:
        while True:
            time.sleep(1.0)
    finally:
        editor.close()
        server.stop()
