"""One record per generation run: the request goes in whole (CLI -> proposer -> harness), the
result comes out with its attempts, and the transcript is written from the result."""

from __future__ import annotations

import json

import pytest
from test_harness import GOOD, LOW, PLAN, ScriptedClient, block
from test_proposer import RoleClient

import reference_gen.harness as harness
from mimic_cli.main import main as mimic_main
from reference_gen import (
    Attempt,
    GenerationOptions,
    GenerationRequest,
    generate,
    proposer,
    run_generation,
)
from reference_gen.agents.requests import Proposal
from reference_gen.generation_result import TRANSCRIPT_VERSION

DIAGNOSIS = "1. Symptom: base too low. Fix: raise HEIGHT to 0.40 m."


def _repaired_run(**kwargs):
    client = ScriptedClient(
        [PLAN, block(LOW), DIAGNOSIS, block(GOOD)],
        usage=[(1000, 200), (3000, 900), (3500, 300), (4000, 950)],
    )
    return generate("bounce the body softly", "go2w", client=client, **kwargs)


def test_attempts_hold_program_report_diagnosis_tokens_and_seconds():
    result = _repaired_run(save=False)
    first, second = result.attempts
    assert isinstance(first, Attempt) and isinstance(second, Attempt)
    assert first.index == 0 and second.index == 1
    assert first.program == LOW.lstrip("\n") and second.program == GOOD.lstrip("\n")
    assert not first.passed and first.report["tests"]["base_height"]["passed"] is False
    assert second.passed and second.report["passed"] is True
    assert first.diagnosis == DIAGNOSIS and second.diagnosis is None
    assert first.tokens == {"input": 3000 + 3500, "output": 900 + 300}  # coder + its diagnosis
    assert second.tokens == {"input": 4000, "output": 950}  # the modifier's reply
    # the planner's call belongs to the run, not to an attempt
    assert result.tokens["input"] == 1000 + sum(a.tokens["input"] for a in result.attempts)
    assert all(a.seconds > 0 for a in result.attempts)
    assert "base_height" in first.summary
    assert result.reports == [first.report, second.report]
    assert result.programs == [first.program, second.program]


def test_the_transcript_is_written_from_the_result():
    result = _repaired_run(model="test-model")
    written = json.loads(result.transcript_path.read_text())
    assert written == json.loads(json.dumps(result.to_transcript()))
    assert written["version"] == TRANSCRIPT_VERSION == 3
    assert written["request"] == result.request.to_dict()
    assert written["request"]["options"]["model"] == "test-model"
    assert [a["diagnosis"] for a in written["attempts"]] == [DIAGNOSIS, None]
    assert [a["tokens"] for a in written["attempts"]] == [a.tokens for a in result.attempts]
    assert len(written["calls"]) == len(result.calls) == 4
    assert written["skill"] == result.skill == "SoftBounce"
    assert written["reference_path"] == str(result.path) and result.path.is_file()
    assert written["env_id"] == result.env_id == "MimicGo2W-SoftBounce-v0"
    assert written["finished"] and written["started"] <= written["finished"]
    assert written["tokens_by_role"]["diagnosis"] == {"input": 3500, "output": 300, "calls": 1}


def test_a_request_checks_its_values_when_it_is_made():
    with pytest.raises(ValueError, match="mode"):
        GenerationOptions(mode="zero-shot")
    with pytest.raises(ValueError, match="configuration"):
        GenerationOptions(config="C9")
    with pytest.raises(ValueError, match="max_loops"):
        GenerationOptions(max_loops=-1)
    with pytest.raises(ValueError, match="empty"):
        GenerationRequest("   ", "go2w")
    with pytest.raises(ValueError, match="CamelCase"):
        GenerationRequest("hop", "go2w", name="front flip")
    with pytest.raises(ValueError, match="unknown robot"):
        GenerationRequest("hop", "go3")
    request = GenerationRequest("  hop in place  ", "Go2W")
    assert request.prompt == "hop in place" and request.robot == "go2w"
    assert request.options == GenerationOptions() and not request.named
    assert GenerationOptions(mode="direct", max_loops=3).max_attempts == 1
    assert GenerationOptions(max_loops=2).max_attempts == 3


def test_generate_is_the_front_door_of_run_generation():
    options = GenerationOptions(max_loops=1, config="C6", save=False)
    request = GenerationRequest("bounce the body softly", "go2w", options=options)
    direct = run_generation(request, client=ScriptedClient([PLAN, block(GOOD)]))
    front = generate(
        "bounce the body softly",
        "go2w",
        client=ScriptedClient([PLAN, block(GOOD)]),
        max_loops=1,
        config="C6",
        save=False,
    )
    assert front.request == direct.request == request
    assert front.to_dict() | {"seconds": 0} == direct.to_dict() | {"seconds": 0}


def _recording(monkeypatch, module, scripted):
    """Replace ``module.run_generation`` by one that records each request and runs it with
    the ``scripted`` client instead of the one it is given."""
    seen: list[GenerationRequest] = []
    real = harness.run_generation

    def record(request, *, client=None, on_event=None):
        seen.append(request)
        return real(request, client=scripted, on_event=on_event)

    monkeypatch.setattr(module, "run_generation", record)
    return seen


def test_mimic_generate_passes_one_request(monkeypatch, capsys):
    seen = _recording(monkeypatch, harness, ScriptedClient([PLAN, block(GOOD)]))
    argv = ["generate", "bounce the body softly", "--robot", "Go2W", "--name", "Bouncy",
            "--model", "m1", "--max-loops", "2", "--config", "C6", "--token-budget", "0",
            "--no-save"]  # fmt: skip
    assert mimic_main(argv) == 0
    options = GenerationOptions(
        backend="anthropic", model="m1", config="C6", max_loops=2, token_budget=None, save=False
    )
    assert seen == [GenerationRequest("bounce the body softly", "go2w", "Bouncy", None, options)]
    assert "PASSED" in capsys.readouterr().out


def test_proposer_makes_one_request_per_proposal_from_the_batch_options(monkeypatch):
    seen = _recording(monkeypatch, proposer, RoleClient())
    props = [
        Proposal("HopA", "hop in place", "Passive limb-driven", True),
        Proposal("SwayB", "sway side to side", "Passive limb-driven", False),
    ]
    options = GenerationOptions(config="C6", max_loops=1, save=False)
    outcomes = proposer.generate_proposals(
        props, "go2w", options, client=RoleClient(), concurrency=1, progress=False
    )
    assert all(o.passed for o in outcomes)
    assert [(r.prompt, r.name, r.aerial) for r in seen] == [
        ("hop in place", "HopA", True),
        ("sway side to side", "SwayB", False),
    ]
    # one set of options for the batch, with the client's backend and model resolved once
    assert {r.options for r in seen} == {seen[0].options}
    assert seen[0].options.config == "C6" and seen[0].options.max_loops == 1
    assert seen[0].options.backend == "custom" and seen[0].options.model


def test_mimic_propose_hands_the_proposer_one_options_record(monkeypatch, tmp_path):
    got = []

    def fake(proposals, robot, options, **kwargs):
        got.append((robot, options, kwargs))
        return []

    monkeypatch.setattr(
        proposer,
        "propose_skills",
        lambda robot, n, **kw: proposer.ProposalBatch(
            robot, n, [Proposal("HopA", "hop", "Passive limb-driven", True)]
        ),
    )
    monkeypatch.setattr(proposer, "generate_proposals", fake)
    argv = ["propose", "--n", "1", "--config", "C5", "--max-loops", "2", "--mode", "direct",
            "--token-budget", "0", "--out", str(tmp_path / "s.json"), "--no-progress"]  # fmt: skip
    mimic_main(argv)
    ((robot, options, kwargs),) = got
    assert robot == "go2w" and kwargs == {"concurrency": 4, "progress": False}
    assert options == GenerationOptions(
        backend="anthropic", config="C5", max_loops=2, mode="direct", token_budget=None
    )


def test_failed_runs_in_the_same_second_each_keep_their_transcript(monkeypatch):
    import datetime

    from mimic_envs.references import user_reference_dir
    from reference_gen import generation_result

    class Frozen(datetime.datetime):
        @classmethod
        def now(cls, tz=None):
            return datetime.datetime(2026, 1, 1, 12, 0, 0, tzinfo=tz)

    monkeypatch.setattr(generation_result._dt, "datetime", Frozen)
    paths = []
    for _ in range(3):
        client = ScriptedClient([PLAN, block(LOW)])
        result = generate("bounce the body softly", "go2w", client=client, max_loops=0, name="Sq")
        assert not result.passed
        paths.append(result.transcript_path)
    assert [p.name for p in paths] == [
        "Sq-20260101T120000.transcript.json",
        "Sq-20260101T120000-2.transcript.json",
        "Sq-20260101T120000-3.transcript.json",
    ]
    folder = user_reference_dir() / "go2w" / "failed"
    assert sorted(folder.iterdir()) == sorted(paths)  # no temporary file left behind
    for path in paths:
        assert json.loads(path.read_text())["request"]["name"] == "Sq"


def test_a_built_in_name_is_refused_before_any_call_and_the_message_says_shadow():
    from mimic_envs.references import ReferenceExistsError

    client = ScriptedClient([])
    with pytest.raises(ReferenceExistsError, match=r"built-in reference.*shadow it"):
        generate("trot", "go2", client=client, name="Trot")
    assert client.requests == []
