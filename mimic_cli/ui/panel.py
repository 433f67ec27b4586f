"""The keyframe editor's control panel: sliders, timeline, mirror / undo, verdict, files."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from mimic_cli.ui.timeline import timeline_html
from mimic_envs.references import MIN_DURATION_S
from mimic_envs.robots import LEGS

if TYPE_CHECKING:
    from mimic_cli.ui.editor import KeyframeEditor
    from reference_gen.keyframes import Keyframe, KeyframeSession
    from reference_gen.validation.report import UnitTestReport

AXES = ("X", "Y", "Z")
FOOT_RANGE = {"X": (-0.7, 0.7), "Y": (-0.5, 0.5), "Z": (-0.7, 0.3)}
BASE_RANGE = {"x": (-3.0, 3.0), "y": (-3.0, 3.0), "z": (0.0, 1.2)}
ANGLE_LIMIT = 2.0 * math.pi + 0.5  # room for a flip's pitch counting past pi
POSITION_STEP, ANGLE_STEP = 0.005, 0.01
"""Steps of the position (m) and angle (rad) sliders."""
CONFIGS = ("C1", "C2", "C3", "C4", "C6", "C7")
"""Unit-test configs offered (C5 runs C4's tests here; C6 adds the slip tests, C7 also joint
speed and dynamic plausibility)."""


def take(checkbox) -> bool:
    """A checkbox's value, unticking it: a tick serves one click of its button (before the
    action runs, so a failed action unticks it too)."""
    value = bool(checkbox.value)
    checkbox.value = False
    return value


def slider_edit(shown, actual, lo, hi, step: float) -> np.ndarray:
    """The values a group of sliders asks for: a slider the user did not move keeps the
    keyframe's own value, which it may show clipped to the slider's range (a spin's yaw past
    ``ANGLE_LIMIT``, a base far from the origin) or rounded to its ``step`` (the browser
    rounds a value set off the grid, and may send the rounded value back). A move is at least
    one step; within half a step the slider has not been moved."""
    actual = np.asarray(actual, dtype=float)
    shown = np.asarray(shown, dtype=float)
    untouched = np.abs(shown - np.clip(actual, lo, hi)) < 0.5 * step
    return np.where(untouched, actual, shown)


class EditorPanel:
    """Builds the GUI of ``editor`` in ``server.gui`` and wires it to the session."""

    def __init__(self, server, editor: KeyframeEditor) -> None:
        self.editor = editor
        gui = server.gui
        g = editor._guard
        self.status = gui.add_markdown("")
        # a lasting state (autosave stopped after a conflict): no action clears it
        self.autosave_status = gui.add_markdown("")
        with gui.add_folder("Timeline"):
            self.timeline = gui.add_html("")
            self.phase = gui.add_slider("Phase", 0.0, 1.0, 0.001, 0.0)
            self.keyframe = gui.add_dropdown("Keyframe", ["0"], initial_value="0")
            self.play = gui.add_checkbox("Play", False)
            self.loop = gui.add_checkbox("Loop", True)
            self.target = gui.add_number("Target phase", 0.5, min=0.0, max=1.0, step=0.01)
            self.add = gui.add_button("Add keyframe at phase")
            self.duplicate = gui.add_button("Duplicate to target phase")
            self.move = gui.add_button("Move to target phase")
            self.delete = gui.add_button("Delete keyframe", color="red")
            self.undo = gui.add_button_group("History", ("Undo", "Redo"))
        with gui.add_folder("Base (world)"):
            self.base = {
                a: gui.add_slider(f"base {a}", *BASE_RANGE[a], POSITION_STEP, 0.0)
                for a in ("x", "y", "z")
            }
            for a in ("roll", "pitch", "yaw"):
                self.base[a] = gui.add_slider(a, -ANGLE_LIMIT, ANGLE_LIMIT, ANGLE_STEP, 0.0)
        with gui.add_folder("Feet (base frame)"):
            self.feet = {
                (leg, a): gui.add_slider(f"{leg} {a}", *FOOT_RANGE[a], POSITION_STEP, 0.0)
                for leg in LEGS
                for a in AXES
            }
        with gui.add_folder("Mirror"):
            self.mirror = gui.add_button_group("Mirror", ("left <-> right", "front <-> rear"))
        with gui.add_folder("Motion"):
            self.duration = gui.add_number(
                "Duration (s)", 1.0, min=MIN_DURATION_S, max=60.0, step=0.05
            )
            self.cyclic = gui.add_checkbox("Cyclic", False)
            self.aerial = gui.add_checkbox("Aerial", False)
            self.offset = gui.add_vector3("Cycle offset (x, y, yaw)", (0.0, 0.0, 0.0), step=0.01)
        with gui.add_folder("Unit tests"):
            self.config = gui.add_dropdown("Config", CONFIGS, initial_value="C4")
            self.verdict = gui.add_markdown("")
        with gui.add_folder("File"):
            # one Overwrite per action, unticked after each use: a tick given to replace a
            # program file must not replace the reference the skill box names, and back
            self.skill = gui.add_text("Skill name", editor.session.skill)
            self.overwrite_reference = gui.add_checkbox("Overwrite reference", False)
            self.save = gui.add_button("Save to registry")
            self.program_path = gui.add_text("Program file", "keyframed_motion.py")
            self.overwrite_program = gui.add_checkbox("Overwrite program file", False)
            self.save_program = gui.add_button("Save as program")
            self.load_text = gui.add_text("Load (skill or file)", "")
            self.load = gui.add_button("Load")
            self.file_status = gui.add_markdown("")
        with gui.add_folder("Display"):
            self.trails = gui.add_checkbox("Foot trails", True)
            self.ghost_text = gui.add_text("Ghost (skill or file)", "")
            self.ghost = gui.add_checkbox("Show ghost", False)
        self._wire(g)

    # ------------------------------------------------------------------ wiring
    def _wire(self, g) -> None:
        ed = self.editor
        s = ed.session

        def edit(fn):
            """A control callback that edits the session. Updates the server makes itself (no
            client: a control set back after a failed edit) are dropped before the guard, so
            they neither edit nor clear the message that failure left."""
            guarded = g(fn)

            def cb(event):
                if ed._syncing or event.client is None:
                    return
                guarded(event)

            return cb

        self.phase.on_update(g(lambda e: ed.show_phase(float(self.phase.value))))
        self.keyframe.on_update(edit(lambda e: ed.select(int(self.keyframe.value.split(":")[0]))))
        self.play.on_update(g(lambda e: setattr(ed.player, "playing", bool(self.play.value))))
        self.loop.on_update(g(lambda e: setattr(ed.player, "loop", bool(self.loop.value))))
        self.add.on_click(g(lambda e: ed.select(s.add_keyframe(round(self.phase.value, 4)))))
        self.duplicate.on_click(
            g(lambda e: ed.select(s.duplicate_keyframe(ed.selected, self.target.value)))
        )
        self.move.on_click(g(lambda e: ed.select(s.move_keyframe(ed.selected, self.target.value))))
        self.delete.on_click(g(lambda e: s.delete_keyframe(ed.selected)))
        self.undo.on_click(g(lambda e: ed.step_history(self.undo.value)))

        for h in self.base.values():
            h.on_update(edit(lambda e: self.edit_base()))
        for (leg, _), h in self.feet.items():
            h.on_update(edit(lambda e, leg=leg: self.edit_foot(leg)))
        planes = {"left <-> right": "left-right", "front <-> rear": "front-rear"}
        self.mirror.on_click(g(lambda e: s.mirror(ed.selected, planes[self.mirror.value])))
        self.duration.on_update(edit(lambda e: s.set_timing(duration_s=self.duration.value)))
        self.cyclic.on_update(edit(lambda e: s.set_timing(cyclic=self.cyclic.value)))
        self.aerial.on_update(edit(lambda e: s.set_timing(aerial=self.aerial.value)))
        self.offset.on_update(edit(lambda e: s.set_timing(cycle_offset=self.offset.value)))
        self.config.on_update(g(lambda e: ed.refresh()))

        def file_action(fn):
            return ed._guard(fn, "file_status")

        self.save.on_click(
            file_action(lambda e: ed.save(self.skill.value, take(self.overwrite_reference)))
        )
        self.save_program.on_click(
            file_action(
                lambda e: ed.save_program(self.program_path.value, take(self.overwrite_program))
            )
        )
        self.load.on_click(file_action(lambda e: ed.load(self.load_text.value)))
        self.ghost.on_update(g(lambda e: ed.set_ghost(self.ghost_text.value, self.ghost.value)))
        self.trails.on_update(
            g(lambda e: setattr(ed._trails, "visible", self.trails.value) if ed._trails else None)
        )

    # ------------------------------------------------------------------ slider edits
    def edit_base(self) -> None:
        """Apply the base sliders to the selected keyframe (a slider moved by the user)."""
        ed = self.editor
        k = ed.session.keyframes[ed.selected]
        lo, hi = np.array([BASE_RANGE[a] for a in ("x", "y", "z")]).T
        shown_pos = [self.base[a].value for a in ("x", "y", "z")]
        pos = slider_edit(shown_pos, k.base_pos, lo, hi, POSITION_STEP)
        shown_rpy = [self.base[a].value for a in ("roll", "pitch", "yaw")]
        rpy = slider_edit(shown_rpy, k.base_rpy, -ANGLE_LIMIT, ANGLE_LIMIT, ANGLE_STEP)
        if not (np.array_equal(pos, k.base_pos) and np.array_equal(rpy, k.base_rpy)):
            ed.session.set_base_pose(ed.selected, pos=pos, rpy=rpy, group=("base", ed.selected))

    def edit_foot(self, leg: str) -> None:
        """Apply ``leg``'s foot sliders to the selected keyframe (a slider moved by the user)."""
        ed = self.editor
        k = ed.session.keyframes[ed.selected]
        lo, hi = np.array([FOOT_RANGE[a] for a in AXES]).T
        shown = [self.feet[(leg, a)].value for a in AXES]
        target = slider_edit(shown, k.feet[LEGS.index(leg)], lo, hi, POSITION_STEP)
        ed.session.set_foot(ed.selected, leg, target, group=("foot", ed.selected, leg))

    # ------------------------------------------------------------------ display
    def show_keyframe(self, index: int, k: Keyframe, session: KeyframeSession) -> None:
        """Put the controls on keyframe ``index`` (values only; callbacks are suppressed)."""
        kfs = session.keyframes
        options = [f"{i}: phase {kf.phase:.3f}" for i, kf in enumerate(kfs)]
        self.keyframe.options = options
        self.keyframe.value = options[index]
        for a, v in zip(("x", "y", "z"), k.base_pos, strict=True):
            self.base[a].value = float(np.clip(v, *BASE_RANGE[a]))
        for a, v in zip(("roll", "pitch", "yaw"), k.base_rpy, strict=True):
            self.base[a].value = float(np.clip(v, -ANGLE_LIMIT, ANGLE_LIMIT))
        for j, leg in enumerate(LEGS):
            for n, a in enumerate(AXES):
                self.feet[(leg, a)].value = float(np.clip(k.feet[j, n], *FOOT_RANGE[a]))
        t = session.timing
        self.duration.value = t.duration_s
        self.cyclic.value = t.cyclic
        self.aerial.value = t.aerial
        self.offset.value = tuple(t.cycle_offset)

    def show_verdict(self, report: UnitTestReport, fails: dict[str, np.ndarray]) -> None:
        """The unit-test verdict: each test's value and message, and its failing frames."""
        ref = report.reference
        lines = [f"**{'PASSED' if report.passed else 'FAILED'}** ({report.config}, "
                 f"score {report.score:+.2f})"]  # fmt: skip
        if report.error is not None:
            lines.append(f"- error: {report.error.message}")
        for name, t in report.tests.items():
            mark = "pass" if t.passed else "FAIL"
            line = f"- [{mark}] `{name}` = {t.value:+.3f}: {t.message}"
            frames = fails.get(name)
            if frames is not None and frames.size and ref is not None:
                last = ref.num_frames - 1
                line += (
                    f" (failing phases {frames[0] / last:.3f}..{frames[-1] / last:.3f}, "
                    "red in the timeline)"
                )
            lines.append(line)
        self.verdict.content = "\n".join(lines)
        self._fail_frames = (
            np.unique(np.concatenate(list(fails.values()))) if fails else np.zeros(0, int)
        )
        self._num_frames = ref.num_frames if ref is not None else 2

    def draw_timeline(self, phase: float) -> None:
        """Redraw the timeline strip at ``phase``."""
        kfs = self.editor.session.keyframes
        self.timeline.content = timeline_html(
            phase,
            [k.phase for k in kfs],
            self.editor.selected,
            getattr(self, "_fail_frames", np.zeros(0, int)),
            getattr(self, "_num_frames", 2),
        )
