"""`mimic demo` where the sandbox has no kernel layer (macOS): it runs the package's own built-in
programs without it, says so in one line, and leaves the process requiring isolation again."""

from __future__ import annotations

import pytest
from mac_worker import MAC_LAYERS, use_mac_worker

from mimic_cli import demo
from reference_gen.sandbox import api as sandbox_api
from reference_gen.sandbox import set_unsafe_no_isolation


class Stop(Exception):
    """Ends the demo after its generate, unit-test and register steps."""


def _stop(*args, **kwargs):
    raise Stop


@pytest.fixture(autouse=True)
def _reset_choice():
    yield
    set_unsafe_no_isolation(False)


@pytest.fixture()
def mac_shared(monkeypatch, tmp_path):
    """A fresh shared sandbox whose worker sees macOS (the session's one is put back after)."""
    use_mac_worker(monkeypatch, tmp_path)
    monkeypatch.setattr(sandbox_api, "_shared", None)
    yield
    if sandbox_api._shared is not None:
        sandbox_api._shared.close()


def test_no_note_where_seccomp_works(monkeypatch, capsys):
    report = {"layers": ["seccomp"], "seccomp": True, "problems": []}
    monkeypatch.setattr(sandbox_api, "isolation_report", lambda: report)
    assert demo._isolation_for_builtin_programs() is False
    assert capsys.readouterr().err == ""
    assert sandbox_api.process_unsafe_no_isolation() is False


def test_one_note_where_it_does_not(monkeypatch, capsys):
    report = {"layers": MAC_LAYERS, "seccomp": False, "problems": ["no seccomp filter for Darwin"]}
    monkeypatch.setattr(sandbox_api, "isolation_report", lambda: report)
    assert demo._isolation_for_builtin_programs() is True
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("note: ") and "Darwin" in err
    assert "built-in programs" in err
    sandbox_api.require_isolation(True)  # generate's own check: no second line
    assert capsys.readouterr().err == ""


@pytest.mark.slow
def test_the_demo_generates_on_macos(mac_shared, monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(demo, "_measure_machine", _stop)
    with pytest.raises(Stop):
        demo.run_demo(demo.DemoArgs(out=tmp_path / "demo", progress=False))
    captured = capsys.readouterr()
    notes = [x for x in captured.err.splitlines() if x.strip()]
    assert len(notes) == 1 and notes[0].startswith("note: ") and "Darwin" in notes[0]
    assert "PASSED: 4 of 4 unit tests pass" in captured.out
    assert sandbox_api._shared.isolation()["layers"] == MAC_LAYERS  # it ran on the macOS worker
    assert sandbox_api.process_unsafe_no_isolation() is False  # required again after the demo
