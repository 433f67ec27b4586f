"""LLM failures at the command line: one ``error:`` line (never a traceback), the exit status
by kind, the transcript path, the model line, and what ``mimic propose`` keeps."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

import mimic_cli.commands.generate as generate_cmd
from mimic_cli.main import main as mimic_main
from reference_gen.agents.calls import LLMCallFailed

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "generation"))
from test_llm_failures import ProposerScript, api_error
from test_proposer import skill, skills_json


def fail_with(monkeypatch, exc: BaseException) -> None:
    def run(args):
        raise exc

    monkeypatch.setattr(generate_cmd, "run", run)


def test_an_llm_call_failure_is_one_error_line_with_exit_1(monkeypatch, capsys):
    fail_with(monkeypatch, LLMCallFailed("OverloadedError 529: Overloaded on the planner request"))
    assert mimic_main(["generate", "bob"]) == 1
    err = capsys.readouterr().err
    assert err == "error: OverloadedError 529: Overloaded on the planner request\n"


def sdk_error(status: int, message: str):
    anthropic = pytest.importorskip("anthropic")
    try:  # the SDK's HTTP client: httpx2 in recent SDKs, httpx before
        import httpx2 as http
    except ImportError:
        http = pytest.importorskip("httpx")

    body = {"type": "error", "error": {"type": "x", "message": message}}
    response = http.Response(
        status, request=http.Request("POST", "http://test/v1/messages"), json=body
    )
    return anthropic.APIStatusError(f"Error code: {status}", response=response, body=body)


@pytest.mark.parametrize(("status", "code"), [(401, 2), (404, 2), (529, 1)])
def test_an_sdk_error_that_escapes_is_one_line_too(monkeypatch, capsys, status, code):
    fail_with(monkeypatch, sdk_error(status, "nope"))
    assert mimic_main(["generate", "bob"]) == code
    err = capsys.readouterr().err
    assert err.startswith(f"error: APIStatusError {status}: nope on the request")
    assert err.count("\n") == 1


def test_a_bug_is_still_a_traceback(monkeypatch):
    fail_with(monkeypatch, RuntimeError("a bug"))
    with pytest.raises(RuntimeError, match="a bug"):
        mimic_main(["generate", "bob"])


def test_error_and_interrupt_lines_name_the_transcript(monkeypatch, capsys, tmp_path):
    exc = LLMCallFailed("x")
    exc.transcript_path = tmp_path / "t.json"
    fail_with(monkeypatch, exc)
    assert mimic_main(["generate", "bob"]) == 1
    assert capsys.readouterr().err == f"error: x; transcript: {tmp_path / 't.json'}\n"
    stop = KeyboardInterrupt()
    stop.transcript_path = tmp_path / "t.json"
    fail_with(monkeypatch, stop)
    assert mimic_main(["generate", "bob"]) == 130
    assert capsys.readouterr().err == f"interrupted; transcript: {tmp_path / 't.json'}\n"


def test_generate_prints_the_model_first(monkeypatch, capsys):
    import reference_gen.harness as harness

    monkeypatch.setenv("MIMIC_MODEL", "claude-test-model")
    client = ProposerScript([api_error(401, "invalid x-api-key", "AuthenticationError")])
    monkeypatch.setattr(harness, "make_client", lambda backend, model=None: client)
    assert mimic_main(["generate", "bob the body", "--no-save"]) == 2
    captured = capsys.readouterr()
    assert captured.out.splitlines()[0] == "model: claude-test-model"
    assert "check the API key" in captured.err


@pytest.mark.parametrize("command", [["generate", "bob the body", "--no-save"],
                                     ["propose", "--n", "2", "--dry-run"]])  # fmt: skip
def test_a_missing_api_key_is_the_only_line(monkeypatch, capsys, command):
    pytest.importorskip("anthropic")
    from reference_gen.agents import llm

    monkeypatch.setattr(llm, "_has_credentials", lambda sdk: False)
    assert mimic_main(command) == 2
    captured = capsys.readouterr()
    assert "model:" not in captured.out
    assert captured.err.startswith("error: ANTHROPIC_API_KEY is not set")
    assert len(captured.err.splitlines()) == 1


def test_propose_keeps_what_it_has_when_a_later_call_fails(monkeypatch, capsys, tmp_path):
    from reference_gen import proposer

    client = ProposerScript(
        [
            skills_json([skill("SideHop"), skill("SlowSpin")]),
            api_error(529, "Overloaded", "OverloadedError"),
        ]
    )
    monkeypatch.setattr(proposer, "make_client", lambda backend, model=None: client)
    out = tmp_path / "p.json"
    args = ["propose", "--n", "4", "--batch-size", "2", "--dry-run", "--out", str(out)]
    assert mimic_main(args) == 1
    captured = capsys.readouterr()
    lines = captured.out.splitlines()
    assert captured.err.startswith("model: ")
    assert lines[0] == "proposed 2 of 4 skills in 2 call(s), 140 tokens (100 in / 40 out)"
    assert "SideHop" in captured.out and f"summary: {out}" in captured.out
    assert "error: proposing stopped early: call 2 failed: OverloadedError 529" in captured.err
    data = json.loads(out.read_text())["proposals"]
    assert [p["name"] for p in data["proposals"]] == ["SideHop", "SlowSpin"]
    assert data["error"].startswith("call 2 failed")


def test_propose_refused_on_its_first_call_is_one_line_exit_2(monkeypatch, capsys, tmp_path):
    from reference_gen import proposer

    client = ProposerScript([api_error(401, "invalid x-api-key", "AuthenticationError")])
    monkeypatch.setattr(proposer, "make_client", lambda backend, model=None: client)
    assert mimic_main(["propose", "--n", "3", "--dry-run", "--out", str(tmp_path / "p")]) == 2
    err = capsys.readouterr().err
    assert err.splitlines()[-1].startswith(
        "error: AuthenticationError 401: invalid x-api-key on the skill_proposer"
    )
