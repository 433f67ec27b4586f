"""`--autosave` never replaces a file this editor did not write: two editors on one new path,
a file copied there after start-up, a resumed session changed by another program."""

from __future__ import annotations

import json

import pytest

from mimic_cli.main import main
from reference_gen.keyframes import KeyframeSession
from tests.ui.conftest import free_port


@pytest.fixture
def servers():
    pytest.importorskip("viser")
    from mimic_cli.ui import start_server

    started = []

    def new():
        server, _ = start_server("127.0.0.1", free_port())
        started.append(server)
        return server

    yield new
    for server in started:
        server.stop()


def _editor(servers, session, autosave):
    from mimic_cli.ui.editor import KeyframeEditor

    return KeyframeEditor(servers(), session, autosave=autosave)


def _robot_and_count(path):
    data = json.loads(path.read_text())
    return data["robot"], len(data["keyframes"])


def test_two_editors_on_one_new_path_never_replace_each_other(servers, tmp_path):
    from mimic_cli.commands.keyframe import check_autosave

    path = tmp_path / "S.json"
    first = _editor(servers, KeyframeSession("go2w", duration_s=0.5, cyclic=True), path)
    second = _editor(servers, KeyframeSession("go2", duration_s=1.0), check_autosave(path, None))
    first.session.duplicate_keyframe(0, 0.5)
    assert _robot_and_count(path) == ("go2w", 2)
    second.session.duplicate_keyframe(0, 0.3)  # its first autosave: the file exists now
    assert _robot_and_count(path) == ("go2w", 2)  # editor 1's session is kept
    msg = second.panel.status.content
    assert msg.startswith(f"**autosave to `{path}` failed:** {path} changed on disk since this")
    assert "it is kept, and this editor autosaves no more" in msg
    first.session.duplicate_keyframe(0, 0.25)  # the file is still the one editor 1 wrote
    assert _robot_and_count(path) == ("go2w", 3)
    second.session.duplicate_keyframe(0, 0.6)
    assert _robot_and_count(path) == ("go2w", 3) and "failed" in second.panel.status.content


def test_a_file_copied_to_the_path_after_start_up_is_kept(servers, tmp_path):
    path = tmp_path / "T.json"
    editor = _editor(servers, KeyframeSession("go2w", duration_s=0.5, cyclic=True), path)
    path.write_text('{"precious": "yesterday session"}')
    editor.session.duplicate_keyframe(0, 0.5)
    assert path.read_text() == '{"precious": "yesterday session"}'
    assert "changed on disk since this editor started" in editor.panel.status.content
    assert sorted(p.name for p in tmp_path.iterdir()) == ["T.json"]  # no temporary file left


def test_a_file_changed_after_an_autosave_is_kept(servers, tmp_path):
    path = tmp_path / "S.json"
    editor = _editor(servers, KeyframeSession("go2w"), path)
    editor.session.add_keyframe(0.5)
    KeyframeSession("go2").save_session(path)  # another program replaces it
    editor.session.add_keyframe(0.25)
    assert _robot_and_count(path) == ("go2", 1)
    assert "changed on disk since this editor wrote it" in editor.panel.status.content


def test_a_deleted_autosave_file_is_written_again(servers, tmp_path):
    path = tmp_path / "S.json"
    editor = _editor(servers, KeyframeSession("go2w"), path)
    editor.session.add_keyframe(0.5)
    path.unlink()  # nothing to lose
    editor.session.add_keyframe(0.25)
    assert _robot_and_count(path) == ("go2w", 3)


def test_resuming_replaces_the_opened_session_and_no_later_version(servers, tmp_path):
    from mimic_cli.ui.editor import AutosaveFile

    path = tmp_path / "S.json"
    KeyframeSession("go2w").save_session(path)
    session = KeyframeSession.from_file(path)
    editor = _editor(servers, session, AutosaveFile(path, resume=True))
    session.add_keyframe(0.5)
    assert _robot_and_count(path) == ("go2w", 2)  # the opened session, replaced
    stale = AutosaveFile(path, resume=True)
    session.add_keyframe(0.25)  # the version `stale` saw is gone
    with pytest.raises(FileExistsError, match="changed on disk since this editor wrote it"):
        stale.write(session)
    assert _robot_and_count(path) == ("go2w", 3)
    assert editor.panel.status.content == ""


def test_the_command_resumes_only_the_version_it_opened(monkeypatch, tmp_path, capsys):
    pytest.importorskip("viser")
    from mimic_cli.ui import editor as editor_module

    path = tmp_path / "S.json"
    KeyframeSession("go2w").save_session(path)
    seen = {}

    def edit_and_stop(server, editor):
        editor.session.add_keyframe(0.5)
        seen["after_edit"] = _robot_and_count(path)
        KeyframeSession("go2w").save_session(path)  # another program writes it
        editor.session.add_keyframe(0.25)
        seen["message"] = editor.panel.status.content
        server.stop()

    monkeypatch.setattr(editor_module, "wait_forever", edit_and_stop)
    args = ["keyframe", str(path), "--autosave", str(path), "--port", str(free_port())]
    assert main(args) == 0, capsys.readouterr().err
    assert seen["after_edit"] == ("go2w", 2)
    assert _robot_and_count(path) == ("go2w", 1)  # the other program's file is kept
    assert "changed on disk" in seen["message"]


def test_a_conflict_stops_autosaving_and_stays_shown(servers, tmp_path):
    path = tmp_path / "S.json"
    editor = _editor(servers, KeyframeSession("go2w"), path)
    path.write_text('{"precious": "yesterday session"}')
    editor.session.add_keyframe(0.5)
    sticky = editor.panel.autosave_status.content
    assert sticky.startswith(f"**autosave is off:** {path} changed on disk since this editor")
    assert editor.autosave.conflict is not None
    path.unlink()  # even with nothing left to lose, this editor writes no more
    editor._guard(editor.select)(1)  # another action clears the status message ...
    assert editor.panel.status.content == ""
    editor.session.add_keyframe(0.25)
    assert not path.exists()
    assert editor.panel.autosave_status.content == sticky  # ... not the lasting line
    editor._guard(editor.select)(0)
    assert editor.panel.autosave_status.content == sticky
