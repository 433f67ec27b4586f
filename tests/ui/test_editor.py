"""The editor and viewer in-process (no browser): panel wiring, messages, the extra hint."""

from __future__ import annotations

import sys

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
    editor._guard(editor.save_program)(str(target), False)
    assert "exists" in editor.panel.status.content  # never overwritten silently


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
