"""What protected a run is reported, and where seccomp is missing LLM-written code is refused
unless the user passes --unsafe-no-isolation."""

from __future__ import annotations

import json

import pytest

from mimic_cli.main import main
from reference_gen import check_program
from reference_gen.library.catalogue import load_program
from reference_gen.sandbox import IsolationUnavailableError, require_isolation
from reference_gen.sandbox import api as sandbox

NO_SECCOMP = {"layers": ["no_new_privs"], "seccomp": False, "problems": ["seccomp disabled"]}


def test_check_report_lists_the_layers():
    report = check_program(load_program("go2", "Trot"), "go2")
    info = sandbox.isolation_report()
    assert report.isolation == info["layers"]
    assert "isolation" not in report.to_dict()  # the reference's meta keeps its contract
    if info["seccomp"]:
        assert any("seccomp" in layer for layer in report.isolation)


def test_check_json_lists_the_layers(tmp_path, capsys):
    program = tmp_path / "trot.py"
    program.write_text(load_program("go2", "Trot"))
    assert main(["check", str(program), "--robot", "go2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["isolation"] == sandbox.isolation_report()["layers"]


@pytest.fixture()
def no_seccomp(monkeypatch):
    monkeypatch.setattr(sandbox, "isolation_report", lambda: dict(NO_SECCOMP))
    yield
    sandbox.set_unsafe_no_isolation(False)


def test_refused_without_seccomp(no_seccomp, tmp_path, capsys):
    with pytest.raises(IsolationUnavailableError, match="--unsafe-no-isolation"):
        require_isolation()
    program = tmp_path / "trot.py"
    program.write_text(load_program("go2", "Trot"))
    assert main(["check", str(program), "--robot", "go2"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--unsafe-no-isolation" in err and "seccomp disabled" in err
    assert main(["generate", "trot", "--robot", "go2", "--backend", "offline", "--no-save"]) == 2
    assert "--unsafe-no-isolation" in capsys.readouterr().err


def test_unsafe_flag_lets_it_run(no_seccomp, tmp_path, capsys):
    program = tmp_path / "trot.py"
    program.write_text(load_program("go2", "Trot"))
    assert main(["check", str(program), "--robot", "go2", "--unsafe-no-isolation"]) == 0
    assert sandbox._shared_sandbox().unsafe_no_isolation is True
