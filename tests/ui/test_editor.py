"""The editor and viewer in-process (no browser): panel wiring, messages, the extra hint."""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from mimic_cli.main import main
from reference_gen.keyframes import KeyframeSession
from tests.ui.conftest import free_port


def test_without_viser_the_command_names_the_extra(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "viser", None)
    assert main(["keyframe", "--robot", "go2w"]) == 2
    assert "mimicagent[ui]" in capsys.readouterr().err


@pytest.fixture
def editor(tmp_path):
    pytest.importorskip("viser")
    from mimic_cli.commands.keyframe import open_session
    from mimic_cli.ui import start_server
    from mimic_cli.ui.editor import KeyframeEditor

    server, _ = start_server("127.0.0.1", free_port())
    session = KeyframeSession("go2w")
    ed = KeyframeEditor(
        server, session, loader=lambda t: open_session(t, "go2w"), autosave=tmp_path / "s.json"
    )
    yield ed
    ed.close()
    server.stop()


def test_bad_file_and_unreachable_target_are_messages_in_the_panel(editor, tmp_path):
    bad = tmp_path / "broken.npz"
    bad.write_bytes(b"not a zip")
    editor._guard(editor.load, "file_status")(str(bad))
    msg = editor.panel.file_status.content
    assert "error" in msg and "broken.npz" in msg
    editor._guard(editor.session.set_foot)(0, "FR", (0.2, -0.14, -0.9))
    assert "FR" in editor.panel.status.content and "out of reach" in editor.panel.status.content
    assert len(editor.session.keyframes) == 1


def test_edits_redraw_the_verdict_and_autosave(editor, tmp_path):
    s = editor.session
    s.set_base_pose(0, pos=(0.0, 0.0, 0.05))  # far too low: feet through the floor
    assert "FAIL" in editor.panel.verdict.content
    assert "red in the timeline" in editor.panel.verdict.content
    assert "#e03131" in editor.panel.timeline.content  # failing frames drawn
    s.undo()
    assert "PASSED" in editor.panel.verdict.content
    again = KeyframeSession.from_file(tmp_path / "s.json")
    np.testing.assert_allclose(again.keyframes[0].base_pos, s.keyframes[0].base_pos)


def test_load_a_skill_and_save_a_program(editor, tmp_path):
    editor._guard(editor.load)("Trot")
    assert "loaded" in editor.panel.status.content, editor.panel.status.content
    assert editor.session.cyclic and len(editor.session.keyframes) > 4
    target = tmp_path / "trot_program.py"
    editor._guard(editor.save_program)(str(target), False)
    assert target.is_file() and "def foot_positions" in target.read_text()
    frames = editor.session.frames
    assert f"`mimic check {target} --robot go2w --frames {frames}`" in editor.panel.status.content
    editor._guard(editor.save_program)(str(target), False)
    assert "exists" in editor.panel.status.content  # never overwritten silently


def test_the_check_hint_names_the_sessions_frame_count():
    from mimic_cli.ui.editor import check_command

    session = KeyframeSession("go2w", duration_s=10.0)
    assert check_command(Path("my prog.py"), session) == (
        "mimic check 'my prog.py' --robot go2w --frames 501"
    )


def test_a_bad_motion_argument_is_one_line_error(tmp_path, capsys):
    pytest.importorskip("viser")
    bad = tmp_path / "broken.npz"
    bad.write_bytes(b"not a zip")
    assert main(["keyframe", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "broken.npz" in err and "\n" not in err
    assert main(["keyframe", str(tmp_path / "motion.py")]) == 2
    assert "not found" in capsys.readouterr().err


def test_gizmo_drags_edit_the_selected_keyframe_in_the_base_frame(editor):
    s = editor.session
    s.set_base_pose(0, pos=(0.3, 0.1, 0.40), rpy=(0.0, 0.0, np.pi / 2))  # turned left
    k = s.keyframes[0]
    g = editor.foot_gizmos["FL"]
    g.position = np.asarray(g.position) + np.array([0.0, 0.0, 0.03])  # world up
    editor._on_foot_gizmo(None, "FL")
    np.testing.assert_allclose(s.keyframes[0].feet[0], k.feet[0] + [0, 0, 0.03], atol=1e-6)
    g.position = np.asarray(g.position) + np.array([0.02, 0.0, 0.0])  # world x = base -y
    editor._on_foot_gizmo(None, "FL")
    np.testing.assert_allclose(s.keyframes[0].feet[0], k.feet[0] + [0, -0.02, 0.03], atol=1e-6)
    editor.base_gizmo.position = (0.35, 0.1, 0.38)
    editor._on_base_gizmo(None)
    np.testing.assert_allclose(s.keyframes[0].base_pos, (0.35, 0.1, 0.38), atol=1e-6)
    np.testing.assert_allclose(s.keyframes[0].base_rpy, (0.0, 0.0, np.pi / 2), atol=1e-6)


def test_play_advances_the_phase(editor):
    import time

    editor.player.playing = True
    time.sleep(0.6)
    editor.player.playing = False
    assert editor.panel.phase.value > 0.1  # 1 s motion: about 0.6 (timing is loose on CI)


def test_a_slider_edit_keeps_the_values_the_sliders_show_clipped(editor):
    from mimic_cli.ui.panel import ANGLE_LIMIT

    s = editor.session
    s.set_base_pose(0, pos=(0.0, 0.0, 0.30), rpy=(0.0, 0.0, 9.0))  # a spin's yaw past 2 pi
    panel = editor.panel
    assert panel.base["yaw"].value == pytest.approx(ANGLE_LIMIT)  # shown clipped
    panel.base["z"].value = 0.32  # the user moves only the height slider
    panel.edit_base()
    k = s.keyframes[0]
    assert k.base_pos[2] == pytest.approx(0.32)
    assert k.base_rpy[2] == pytest.approx(9.0)
    feet = k.feet.copy()
    panel.feet[("FL", "Z")].value = float(feet[0, 2] + 0.01)
    panel.edit_foot("FL")
    np.testing.assert_allclose(s.keyframes[0].feet[0], feet[0] + [0.0, 0.0, 0.01], atol=1e-9)


# ---------------------------------------------------------------- review fixes
def _user_moves(handle, value) -> None:
    """What viser does when a browser moves a control: set the value, then run the callbacks
    with that client (a value set in code runs them with no client)."""
    from viser import GuiEvent

    handle._impl.value = type(handle._impl.value)(value)
    for cb in handle._impl.update_cb:
        cb(GuiEvent(client=object(), client_id=1, target=handle))


def test_opening_the_editor_writes_no_autosave(editor, tmp_path):
    assert not (tmp_path / "s.json").exists()  # no edit yet: the file is not touched
    _user_moves(editor.panel.base["z"], 0.30)
    assert KeyframeSession.from_file(tmp_path / "s.json").keyframes[0].base_pos[2] == 0.30


def test_a_failed_slider_edit_keeps_its_error_in_the_panel(editor):
    s = editor.session
    before = s.keyframes[0]
    slider = editor.panel.feet[("FL", "X")]
    _user_moves(slider, 0.7)  # out of reach: the slider is set back, firing its callback
    status = editor.panel.status.content
    assert "cannot do that" in status and "FL" in status and "out of reach" in status
    assert slider.value == pytest.approx(before.feet[0, 0], abs=1e-9)
    assert s.keyframes[0].same_as(before)
    _user_moves(editor.panel.feet[("FL", "Z")], float(before.feet[0, 2] + 0.01))
    assert editor.panel.status.content == ""  # the next user action clears it


def test_a_slider_sent_back_rounded_to_its_step_does_not_move_the_foot(editor):
    """The browser rounds a value set off the slider's grid (0.18645 shows as 0.185) and may
    send it back: that is no edit. One step from the rounded value is."""
    from mimic_cli.ui.panel import POSITION_STEP

    s = editor.session
    feet = s.keyframes[0].feet.copy()
    feet[0, 0] = 0.18645
    s.set_foot(0, "FL", feet[0])
    editor.sync_controls()
    slider = editor.panel.feet[("FL", "X")]
    _user_moves(slider, 0.185)
    assert s.keyframes[0].feet[0, 0] == 0.18645
    _user_moves(slider, 0.185 + POSITION_STEP)
    assert s.keyframes[0].feet[0, 0] == pytest.approx(0.19)


def test_slider_drags_are_one_undo_step_each(editor):
    s = editor.session
    z0 = s.keyframes[0].base_pos[2]
    for z in (0.36, 0.35, 0.34):
        _user_moves(editor.panel.base["z"], z)
    assert s.keyframes[0].base_pos[2] == pytest.approx(0.34)
    assert s.undo() and s.keyframes[0].base_pos[2] == pytest.approx(z0)


def test_the_slip_configs_are_offered_and_save_records_the_one_chosen(editor, isolated_mimic_home):
    from mimic_envs import references

    assert {"C6", "C7"} <= set(editor.panel.config.options)
    editor.panel.config.value = "C6"
    assert "(C6," in editor.panel.verdict.content and "wheel_slip" in editor.panel.verdict.content
    editor._guard(editor.save, "file_status")("KfStand", False)
    assert "C6" in editor.panel.file_status.content, editor.panel.file_status.content
    assert references.load("go2w", "KfStand").meta["unit_tests"]["config"] == "C6"
    editor._guard(editor.save, "file_status")("KfStand", False)
    msg = editor.panel.file_status.content
    assert "tick Overwrite" in msg and "--overwrite" not in msg


def test_saving_a_failing_motion_names_the_failing_tests_in_the_panel(editor, isolated_mimic_home):
    from mimic_envs import references

    s = editor.session
    s.set_base_pose(s.add_keyframe(0.5), pos=(0.0, 0.0, 0.18))  # feet through the floor
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the panel says it: no warning to the server's stderr
        editor._guard(editor.save, "file_status")("KfSunk", False)
    msg = editor.panel.file_status.content
    assert msg.startswith("saved `") and "; **FAILS C4:** ground_penetration" in msg, msg
    assert references.load("go2w", "KfSunk").meta["unit_tests"]["passed"] is False  # kept


def test_a_name_differing_only_in_case_says_so_not_tick_overwrite(editor, isolated_mimic_home):
    editor._guard(editor.save, "file_status")("KfOne", False)
    editor._guard(editor.save, "file_status")("Kfone", True)
    msg = editor.panel.file_status.content
    assert "'Kfone' differs only in case from your reference go2w/KfOne" in msg, msg
    assert "tick Overwrite" not in msg


def test_load_puts_the_loaded_skill_in_the_skill_box(editor):
    editor._guard(editor.load, "file_status")("WheelieRoll")
    assert editor.panel.skill.value == "WheelieRoll" == editor.session.skill


def test_undoing_a_load_brings_back_the_skill_box(editor):
    named = editor.session.skill
    editor._guard(editor.load, "file_status")("WheelieRoll")
    editor.step_history("Undo")
    assert editor.panel.skill.value == named == editor.session.skill
    editor.step_history("Redo")
    assert editor.panel.skill.value == "WheelieRoll" == editor.session.skill


def test_the_duration_box_starts_at_the_shortest_reference():
    from mimic_cli.ui.panel import CONFIGS
    from mimic_envs.references import MIN_DURATION_S

    pytest.importorskip("viser")
    from mimic_cli.ui import start_server
    from mimic_cli.ui.editor import KeyframeEditor

    server, _ = start_server("127.0.0.1", free_port())
    try:
        ed = KeyframeEditor(server, KeyframeSession("go2w"))
        assert ed.panel.duration.min == MIN_DURATION_S
        assert ed.panel.config.options == CONFIGS
        ed._guard(ed.session.set_timing)(duration_s=0.05)
        assert "between 0.1 and 60 seconds" in ed.panel.status.content
        assert ed.session.duration_s == 1.0 and "PASSED" in ed.panel.verdict.content
        with pytest.raises(ValueError, match=r"must end in \.json"):
            KeyframeEditor(server, KeyframeSession("go2w"), autosave=Path("notes.txt"))
        ed.close()
    finally:
        server.stop()


def test_an_autosave_that_would_lose_a_file_is_refused_at_once(tmp_path, capsys):
    pytest.importorskip("viser")
    from mimic_cli.commands.keyframe import check_autosave
    from mimic_envs import references

    flip = references.load("go2w", "FrontFlip")
    npz = references.save(flip, skill="Flip2", folder=tmp_path)  # <robot>/<Skill>.npz, as saved
    before = npz.read_bytes()
    assert main(["keyframe", str(npz), "--autosave", str(npz)]) == 2
    assert "must end in .json" in capsys.readouterr().err
    assert npz.read_bytes() == before
    notes = tmp_path / "notes.txt"
    notes.write_text("mine")
    assert main(["keyframe", "--autosave", str(notes)]) == 2
    assert notes.read_text() == "mine"
    capsys.readouterr()
    day1 = tmp_path / "flip.json"
    KeyframeSession("go2w").save_session(day1)
    kept = day1.read_text()
    assert main(["keyframe", "FrontFlip", "--autosave", str(day1)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (
        f"error: {day1} exists; resume with `mimic keyframe {day1} --autosave {day1}` "
        "or pick a new path"
    )
    assert day1.read_text() == kept
    assert check_autosave(day1, str(day1)) == day1  # resuming that session is fine
    with pytest.raises(ValueError, match="does not exist"):
        check_autosave(tmp_path / "nodir" / "s.json", None)


def test_a_too_short_new_motion_is_a_one_line_error(capsys):
    pytest.importorskip("viser")
    assert main(["keyframe", "--duration", "0.05"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "error: duration must be between 0.1 and 60 seconds, got 0.05"


def test_an_explicit_robot_must_match_a_session_file(tmp_path):
    from mimic_cli.commands.keyframe import open_session

    path = tmp_path / "go2.json"
    KeyframeSession("go2").save_session(path)
    assert open_session(str(path), None).spec.name == "go2"
    with pytest.raises(ValueError, match="is a go2 session; open it with --robot go2"):
        open_session(str(path), "go2w")


def test_load_opens_an_old_spin_session_and_shows_the_note(editor, tmp_path):
    import json

    two_pi = 2.0 * np.pi
    k0 = editor.session.standing_keyframe(0.0)
    kfs = [k0.replace(phase=p, base_rpy=(0.0, 0.0, y)) for p, y in ((0, 0), (1 / 3, two_pi / 3))]
    kfs.append(k0.replace(phase=2 / 3, base_rpy=(0.0, 0.0, 2 * two_pi / 3)))
    old = KeyframeSession("go2w", duration_s=3.0, cyclic=True, keyframes=kfs).to_dict()
    old["cycle_offset"] = [0.0, 0.0, 0.0]  # as the tool wrote it before turns were checked
    path = tmp_path / "spin.json"
    path.write_text(json.dumps(old))
    editor._guard(editor.load, "file_status")(str(path))
    assert "loaded" in editor.panel.file_status.content and "the same loop" in (
        editor.panel.file_status.content
    )
    assert editor.session.timing.cycle_offset[2] == pytest.approx(two_pi)
    assert editor.panel.offset.value[2] == pytest.approx(two_pi)
    editor._guard(editor.session.set_base_pose)(2, rpy=(0.0, 0.0, 4.3))  # it edits on
    assert editor.session.keyframes[2].base_rpy[2] == 4.3


def test_a_flip_opened_with_two_keyframes_is_still_a_flip():
    from mimic_cli.commands.keyframe import open_session

    s = open_session("FrontFlip", "go2w", max_keyframes=2)
    pitch = [k.base_rpy[1] for k in s.keyframes]
    assert pitch[-1] - pitch[0] == pytest.approx(2 * np.pi, abs=0.05)
    assert max(np.diff(pitch)) < np.pi


def _teleport(session: KeyframeSession) -> None:
    """Two keyframes 5 ms apart, the second 30 cm away: a jump the executor refuses."""
    session.add_keyframe(0.5)
    session.set_base_pose(session.add_keyframe(0.505), pos=(0.3, 0.0, 0.3))


def test_a_jumping_motion_is_refused_in_the_file_status_and_nothing_is_written(
    editor, tmp_path, isolated_mimic_home
):
    _teleport(editor.session)
    assert "error: the motion jumps between frames" in editor.panel.verdict.content
    editor._guard(editor.save, "file_status")("Jumpy", False)
    msg = editor.panel.file_status.content
    assert msg.startswith("**error:** not saved: the motion jumps"), msg
    assert "keyframes 1 (phase 0.500) and 2 (phase 0.505)" in msg
    assert not list(isolated_mimic_home.rglob("*.npz"))
    target = tmp_path / "jumpy.py"
    editor._guard(editor.save_program, "file_status")(str(target), False)
    assert "program not written" in editor.panel.file_status.content
    assert not target.exists()
    assert (tmp_path / "s.json").is_file()  # the autosave (the working file) still happens


def test_opening_a_refused_motion_prints_why_saving_will_be_refused(tmp_path):
    from mimic_cli.commands.keyframe import open_session, opening_notes

    session = KeyframeSession("go2w")
    assert opening_notes(session) == []
    _teleport(session)
    path = session.save_session(tmp_path / "jumpy.json")
    notes = opening_notes(open_session(str(path), None))  # it opens, with a note
    assert len(notes) == 1 and notes[0].startswith("note: saving or exporting is refused")
    assert "keyframes 1 (phase 0.500) and 2 (phase 0.505)" in notes[0]


def _user_clicks(button) -> None:
    """What viser does when a browser clicks ``button``."""
    from viser import GuiEvent

    for cb in button._impl.update_cb:
        cb(GuiEvent(client=object(), client_id=1, target=button))


def test_overwriting_a_reference_says_what_it_replaced_and_deleted(editor, isolated_mimic_home):
    from mimic_envs import references

    panel = editor.panel
    panel.skill.value = "KfStand"
    _user_clicks(panel.save)
    assert panel.file_status.content.startswith("saved `"), panel.file_status.content
    path = references.find("go2w", "KfStand")
    transcript = path.with_name("KfStand.transcript.json")
    transcript.write_text('{"prompt": "a generated stand"}')  # as `mimic generate` leaves it
    panel.overwrite_reference.value = True
    _user_clicks(panel.save)
    msg = panel.file_status.content
    assert msg.startswith(f"replaced `{path}` (unit tests C4); env id **MimicGo2W-KfStand-v0**")
    assert msg.endswith("; deleted `KfStand.transcript.json` (it described the replaced reference)")
    assert not transcript.exists()
    panel.skill.value = "WheelieRoll"  # a built-in: shadowed, not replaced
    panel.overwrite_reference.value = True
    _user_clicks(panel.save)
    msg = panel.file_status.content
    assert msg.startswith("saved `") and "shadows the built-in WheelieRoll" in msg, msg
    assert "`mimic remove WheelieRoll --robot go2w` brings it back" in msg


def test_each_file_action_has_its_own_overwrite_unticked_after_use(editor, tmp_path):
    from mimic_envs import references

    panel = editor.panel
    panel.skill.value = "KfStand"
    _user_clicks(panel.save)
    before = references.find("go2w", "KfStand").read_bytes()
    program = tmp_path / "prog.py"
    program.write_text("# mine\n")
    panel.program_path.value = str(program)
    panel.overwrite_program.value = True  # the user ticks it to rewrite the program file
    _user_clicks(panel.save_program)
    assert panel.file_status.content.startswith(f"replaced `{program}`")
    assert panel.overwrite_program.value is False and panel.overwrite_reference.value is False
    _user_clicks(panel.save)  # then Save to registry, the skill box still naming KfStand
    assert "tick Overwrite reference to replace it" in panel.file_status.content
    assert references.find("go2w", "KfStand").read_bytes() == before
    _user_clicks(panel.save_program)  # the tick served one click
    assert "tick Overwrite program file to replace it" in panel.file_status.content
    panel.overwrite_reference.value = True
    editor.session.set_timing(duration_s=0.4)
    _user_clicks(panel.save_program)  # a reference tick is not a program tick
    assert "tick Overwrite program file" in panel.file_status.content
    assert panel.overwrite_reference.value is True  # untouched by the program's button


# ---------------------------------------------------------------- second review
def _autosaved(tmp_path) -> dict:
    import json

    return json.loads((tmp_path / "s.json").read_text())


def test_load_autosaves_the_loaded_motions_name_and_frames(editor, tmp_path):
    other = KeyframeSession("go2w", duration_s=2.0, frames=321, skill="LongStand")
    other.add_keyframe(0.5)
    path = other.save_session(tmp_path / "long.json")
    editor._guard(editor.load, "file_status")(str(path))
    assert "loaded" in editor.panel.file_status.content, editor.panel.file_status.content
    saved = _autosaved(tmp_path)
    assert (saved["skill"], saved["frames"], len(saved["keyframes"])) == ("LongStand", 321, 2)
    assert editor.reference.num_frames == 321  # the verdict right after Load: its frames


def test_save_autosaves_the_name_saved_under(editor, tmp_path, isolated_mimic_home):
    editor.session.add_keyframe(0.5)
    assert _autosaved(tmp_path)["skill"] == "KeyframedMotion"
    editor._guard(editor.save, "file_status")("KfNamed", False)
    assert editor.panel.file_status.content.startswith("saved `")
    assert _autosaved(tmp_path)["skill"] == "KfNamed"
    assert KeyframeSession.from_file(tmp_path / "s.json").skill == "KfNamed"  # resumed


def test_a_new_motions_first_save_uses_its_default_name(editor, isolated_mimic_home):
    panel = editor.panel
    assert panel.skill.value == "KeyframedMotion"
    _user_clicks(panel.save)
    msg = panel.file_status.content
    assert msg.startswith("saved `") and "MimicGo2W-KeyframedMotion-v0" in msg, msg
    panel.skill.value = "  "
    _user_clicks(panel.save)
    assert panel.file_status.content == (
        "**error:** type a skill name in the Skill name box to save to the registry"
    )


def test_an_edit_marks_the_file_status_out_of_date(editor, tmp_path):
    from mimic_cli.ui.editor import EDITED_SINCE

    target = tmp_path / "prog.py"
    editor._guard(editor.save_program, "file_status")(str(target), False)
    wrote = editor.panel.file_status.content
    assert wrote.startswith("wrote `")
    _user_moves(editor.panel.base["z"], 0.30)
    _user_moves(editor.panel.base["z"], 0.31)
    assert editor.panel.file_status.content == wrote + EDITED_SINCE  # once


def test_saving_under_a_builtins_name_says_it_is_a_builtin(editor, isolated_mimic_home):
    from mimic_envs import references

    editor._guard(editor.save, "file_status")("FrontFlip", False)
    assert editor.panel.file_status.content == (
        "**error:** go2w/FrontFlip is a built-in reference; tick Overwrite reference to save "
        "yours in its place (`mimic remove FrontFlip --robot go2w` brings the built-in back), "
        "or type another skill name"
    )
    assert references.find("go2w", "FrontFlip", source="user") is None


def test_save_as_program_refuses_a_folder_and_a_missing_folder(editor, tmp_path):
    folder = tmp_path / "adir.py"
    folder.mkdir()
    editor._guard(editor.save_program, "file_status")(str(folder), True)
    assert editor.panel.file_status.content == (
        f"**error:** {folder} is a folder; give a .py file name"
    )
    missing = tmp_path / "nodir" / "prog.py"
    editor._guard(editor.save_program, "file_status")(str(missing), False)
    assert editor.panel.file_status.content == (
        f"**error:** program file {missing}: folder {missing.parent} does not exist"
    )
    assert not missing.parent.exists()


def test_a_relative_program_path_is_named_in_full(editor, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    editor._guard(editor.save_program, "file_status")("keyframed_motion.py", False)
    full = (tmp_path / "keyframed_motion.py").resolve()
    msg = editor.panel.file_status.content
    assert full.is_file() and msg.startswith(f"wrote `{full}`; check it with `mimic check {full} ")
