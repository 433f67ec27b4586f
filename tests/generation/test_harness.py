"""The MimicAgent harness (planner -> coder -> check -> diagnosis -> modifier) with scripted
LLM clients, the transcript, the saved reference, and the `mimic generate` command."""

from __future__ import annotations

import builtins
import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from mimic_cli.main import main as mimic_main
from mimic_envs.references import ReferenceExistsError, load, save, user_reference_dir
from reference_gen import GenerationResult, generate
from reference_gen.agents.llm import OfflinePromptError, text_message
from reference_gen.harness import LLMRequestError

# --------------------------------------------------------------------------- programs

GOOD = textwrap.dedent(
    """
    import math
    import numpy as np

    DURATION = 2.0
    CYCLIC = True
    AERIAL = False
    HEIGHT = 0.40  # m, trunk centre
    WHEEL_RADIUS = 0.086


    def base_position(phi):
        return (0.0, 0.0, HEIGHT + 0.02 * math.sin(2.0 * math.pi * phi))


    def base_orientation(phi):
        return (0.0, 0.0, 0.0)


    def foot_positions(phi):
        z = WHEEL_RADIUS - base_position(phi)[2]  # wheels stay on the ground
        return np.array([[0.19, 0.142, z], [0.19, -0.142, z], [-0.20, 0.142, z], [-0.20, -0.142, z]])
    """
)
"""A gentle body bob on Go2-W that passes every C4 test."""

LOW = GOOD.replace("HEIGHT = 0.40", "HEIGHT = 0.05")
"""The same with the trunk 5 cm above the ground: base_height (and more) fail."""

RAISES = GOOD.replace(
    "    return (0.0, 0.0, 0.0)", '    raise RuntimeError("boom-7f3a in base_orientation")'
)
FORBIDDEN = "import os\n" + GOOD


def block(source: str) -> str:
    return f"Here is the program.\n\n```python\n{source}```\n"


PLAN = "NAME: SoftBounce\n\n## Intent and stability strategy\nBob the body gently.\n"


# --------------------------------------------------------------------------- fakes


class ScriptedClient:
    """Returns queued replies in order and records every request (the DESIGN client API)."""

    def __init__(self, replies, usage=(100, 50)):
        self.replies = list(replies)
        self.usage = usage
        self.requests: list[dict] = []
        self.messages = self

    def create(self, *, model, max_tokens, system, messages):
        self.requests.append(
            {"model": model, "max_tokens": max_tokens, "system": system, "messages": messages}
        )
        if not self.replies:
            raise AssertionError("the harness made more calls than scripted")
        reply = self.replies.pop(0)
        usage = self.usage[len(self.requests) - 1] if isinstance(self.usage, list) else self.usage
        return text_message(reply, *usage)

    @property
    def roles(self) -> list[str | None]:
        """Each request's role, read from its first system line; None when that line is not
        ``ROLE: <role>``, so a missing role line fails the comparison instead of becoming one."""
        first = [r["system"].split("\n", 1)[0] for r in self.requests]
        return [
            line.removeprefix("ROLE: ") if line.startswith("ROLE: ") else None for line in first
        ]

    def user(self, i: int) -> str:
        return self.requests[i]["messages"][-1]["content"]


# --------------------------------------------------------------------------- the loop


def test_failed_unit_test_is_diagnosed_and_repaired():
    client = ScriptedClient(
        [PLAN, block(LOW), "1. Symptom: base too low. Fix: raise HEIGHT to 0.40 m.", block(GOOD)],
        usage=[(1000, 200), (3000, 900), (3500, 300), (4000, 950)],
    )
    result = generate("bounce the body softly", "go2w", client=client, max_loops=3)

    assert isinstance(result, GenerationResult)
    assert result.passed
    assert result.loops_used == 1
    assert result.passed_at_loop == 1
    assert result.passed_by_loop == [False, True, True, True]
    assert result.stop_reason == "passed"
    assert client.roles == ["planner", "coder", "diagnosis", "modifier"]
    first = result.reports[0]
    assert not first["passed"] and not first["tests"]["base_height"]["passed"]
    assert result.reports[1]["passed"]
    # the diagnosis sees the failing test's message, the modifier the diagnosis and the report
    assert first["tests"]["base_height"]["message"] in client.user(2)
    assert "HEIGHT = 0.05" in client.user(2)
    assert "raise HEIGHT to 0.40 m" in client.user(3)
    assert "base_height" in client.user(3)
    assert result.tokens == {"input": 11500, "output": 2350, "total": 13850, "calls": 4}
    assert result.program.strip() == GOOD.strip()
    assert result.plan.startswith("NAME: SoftBounce")
    assert result.skill == "SoftBounce"
    assert result.env_id == "MimicGo2W-SoftBounce-v0"
    assert result.path == user_reference_dir() / "go2w" / "SoftBounce.npz"


def test_every_request_starts_with_its_role_and_follows_the_client_contract():
    tests = block(
        "import numpy as np\n\n\ndef check_height(ref):\n"
        '    z = float(ref["base_pos"][:, 2].min())\n'
        '    return z, z > 0.3, f"min height {z:.3f} m"\n'
    )
    client = ScriptedClient([PLAN, tests, block(GOOD)])
    result = generate("bounce the body softly", "go2w", client=client, config="C5")
    assert result.passed
    expected_roles = ["planner", "unit_test_proposer", "coder"]
    assert client.roles == expected_roles
    for req, role in zip(client.requests, expected_roles, strict=True):
        assert req["system"].startswith(f"ROLE: {role}\n")
        assert isinstance(req["max_tokens"], int) and req["max_tokens"] > 0
        assert req["messages"][-1]["role"] == "user"
        assert "{{" not in req["system"] and "{{" not in req["messages"][-1]["content"]
    assert result.reports[0]["config"] == "C5"
    assert result.reports[0]["tests"]["skill_height"]["passed"]
    assert "check_height" in client.requests[2]["system"]  # the coder knows the C5 test
    assert load("go2w", "SoftBounce").meta["skill_tests"].startswith("import numpy")


def test_planner_context_holds_the_robot_model_and_the_program_api():
    client = ScriptedClient([PLAN, block(GOOD)])
    generate("bounce the body softly", "go2w", client=client)
    system = client.requests[0]["system"]
    from mimic_envs.robots import load as load_robot

    assert load_robot("go2w").describe() in system
    for needle in ("foot_positions(phi)", "DURATION", "ground_penetration", "NAME:", "Hand-off"):
        assert needle in system
    assert "<skill_prompt>\nbounce the body softly\n</skill_prompt>" in client.user(0)
    assert PLAN.strip() in client.user(1)


def test_program_that_never_passes_stops_at_max_loops():
    diag = "1. Symptom: too low."
    client = ScriptedClient([PLAN, block(LOW), diag, block(LOW), diag, block(LOW)])
    result = generate("bounce the body softly", "go2w", client=client, max_loops=2)
    assert not result.passed
    assert result.loops_used == 2
    assert result.passed_at_loop is None
    assert result.passed_by_loop == [False, False, False]
    assert result.stop_reason.startswith("max_loops")
    assert "base_height" in result.stop_reason
    assert len(result.reports) == 3 and len(client.requests) == 6
    assert result.path is None and result.env_id is None
    assert not (user_reference_dir() / "go2w" / "SoftBounce.npz").exists()
    failed = list((user_reference_dir() / "go2w" / "failed").glob("SoftBounce-*.transcript.json"))
    assert len(failed) == 1 and result.transcript_path == failed[0]


def test_malformed_replies_and_broken_programs_are_fed_back():
    diag = "1. Symptom: see the report."
    client = ScriptedClient(
        [
            PLAN,
            "I would write the program like this: base goes up and down.",  # no code block
            diag,
            block(RAISES),  # raises at run time
            diag,
            block(FORBIDDEN),  # forbidden import
            diag,
            block(GOOD),
        ]
    )
    result = generate("bounce the body softly", "go2w", client=client, max_loops=3)
    assert result.passed and result.passed_at_loop == 3 and result.loops_used == 3
    kinds = [r["error"]["kind"] if r["error"] else None for r in result.reports]
    assert kinds == ["reply_format", "exception", "forbidden_import", None]
    assert client.roles == ["planner", "coder"] + ["diagnosis", "modifier"] * 3
    # each failure reaches the next diagnosis (and modifier) request verbatim
    assert "no ```python code block" in client.user(2)
    assert "no previous program" in client.user(3)
    assert "boom-7f3a in base_orientation" in client.user(4)
    assert "boom-7f3a in base_orientation" in client.user(5)
    assert "import of 'os' is not allowed" in client.user(6)
    assert result.programs[0] is None and result.programs[1] == RAISES.lstrip("\n")


def test_two_code_blocks_count_as_a_failed_attempt():
    two = block(GOOD) + "\nand a variant\n" + block(GOOD)
    client = ScriptedClient([PLAN, two, "use one block", block(GOOD)])
    result = generate("bounce the body softly", "go2w", client=client)
    assert result.passed_at_loop == 1
    assert result.reports[0]["error"]["kind"] == "reply_format"
    assert "2 ```python blocks" in client.user(2)


def test_direct_mode_makes_exactly_one_call():
    client = ScriptedClient([block(GOOD)])
    result = generate("bounce the body softly", "go2w", client=client, mode="direct")
    assert result.passed and result.passed_at_loop == 0
    assert client.roles == ["coder"]
    assert "<plan>" not in client.user(0)
    assert result.plan is None
    assert result.skill == "BounceBody"  # no NAME line: the prompt's first content words
    assert result.reference.meta["generator"].startswith("direct")
    assert "NAME:" in client.user(0)  # the coder is asked for a name

    client = ScriptedClient([block(LOW)])
    result = generate("bounce the body low", "go2w", client=client, mode="direct", max_loops=3)
    assert not result.passed and len(client.requests) == 1
    assert result.passed_by_loop == [False]
    assert result.stop_reason.startswith("direct")


def test_transcript_and_meta_record_everything():
    client = ScriptedClient([PLAN, block(LOW), "raise it", block(GOOD)], usage=(10, 5))
    result = generate("bounce the body softly", "go2w", client=client, model="test-model")
    path = user_reference_dir() / "go2w" / "SoftBounce.transcript.json"
    assert result.transcript_path == path and path.is_file()
    data = json.loads(path.read_text())
    assert len(data["calls"]) == len(client.requests) == 4
    for call, req in zip(data["calls"], client.requests, strict=True):
        assert call["system"] == req["system"]
        assert call["messages"] == req["messages"]
        assert call["model"] == "test-model"
        assert call["usage"] == {"input_tokens": 10, "output_tokens": 5}
        assert isinstance(call["response"], str) and call["seconds"] >= 0
    assert [c["role"] for c in data["calls"]] == ["planner", "coder", "diagnosis", "modifier"]
    assert client.roles == ["planner", "coder", "diagnosis", "modifier"]
    assert [a["program"] for a in data["attempts"]] == [LOW.lstrip("\n"), GOOD.lstrip("\n")]
    assert data["attempts"][0]["report"]["passed"] is False
    assert data["attempts"][1]["report"]["passed"] is True
    assert data["tokens"] == {"input": 40, "output": 20, "total": 60, "calls": 4}
    assert data["passed"] is True and data["passed_at_loop"] == 1
    assert data["env_id"] == "MimicGo2W-SoftBounce-v0"

    ref = load("go2w", "SoftBounce")
    assert ref.meta["prompt"] == "bounce the body softly"
    assert ref.meta["generator"] == "mimicagent harness test-model"
    assert ref.meta["program"].strip() == GOOD.strip()
    assert ref.meta["plan"].startswith("NAME: SoftBounce")
    assert ref.meta["unit_tests"]["passed"] is True
    assert ref.meta["tokens"]["total"] == 60


def test_existing_name_is_refused_before_any_llm_call():
    generate("bounce the body softly", "go2w", client=ScriptedClient([PLAN, block(GOOD)]))
    client = ScriptedClient([PLAN, block(GOOD)])
    with pytest.raises(ReferenceExistsError, match="overwrite"):
        generate("bounce", "go2w", client=client, name="SoftBounce")
    assert client.requests == []
    # a derived name that is taken gets a suffix; overwrite=True replaces
    result = generate("bounce", "go2w", client=ScriptedClient([PLAN, block(GOOD)]))
    assert result.skill == "SoftBounce2"
    result = generate(
        "bounce",
        "go2w",
        client=ScriptedClient([block(GOOD)]),
        name="SoftBounce",
        mode="direct",
        overwrite=True,
    )
    assert (
        result.path.name == "SoftBounce.npz"
        and load("go2w", "SoftBounce").meta["prompt"] == "bounce"
    )


def test_generated_names_avoid_every_registered_skill():
    from reference_gen.generation_result import free_skill_name

    assert free_skill_name("go2", "Trot", overwrite=False) == "Trot2"  # a built-in name
    save(load("go2", "Trot").with_meta(skill="Trot2"))
    assert free_skill_name("go2", "Trot", overwrite=False) == "Trot3"
    assert free_skill_name("go2", "Trot", overwrite=True) == "Trot"
    assert free_skill_name("go2w", "Trot2", overwrite=False) == "Trot2"  # names are per robot
    # a name that differs only in case from another is never free, even to overwrite
    assert free_skill_name("go2", "TROT2", overwrite=True) == "TROT22"  # your Trot2


def test_a_name_that_differs_only_in_case_is_refused_before_any_llm_call():
    generate("bounce the body softly", "go2w", client=ScriptedClient([PLAN, block(GOOD)]))
    client = ScriptedClient([PLAN, block(GOOD)])
    with pytest.raises(ReferenceExistsError, match="differs only in case from your reference"):
        generate("bounce", "go2w", client=client, name="Softbounce", overwrite=True)
    assert client.requests == []


def test_name_falls_back_to_the_prompt_words():
    client = ScriptedClient(["## Intent\nno name line here", block(GOOD)])
    result = generate("gently bob the chassis", "go2w", client=client, save=False)
    assert result.skill == "BobChassis"
    assert result.path is None and result.transcript_path is None
    assert result.transcript["calls"]  # still kept in memory


def test_token_budget_stops_the_run_with_a_reason():
    client = ScriptedClient([PLAN, block(LOW), "diag", block(GOOD)], usage=(150, 50))
    result = generate("bounce the body softly", "go2w", client=client, token_budget=300)
    assert not result.passed
    assert result.stop_reason.startswith("token_budget")
    assert "300" in result.stop_reason
    assert client.roles == ["planner", "coder"]
    assert result.tokens["total"] == 400


def test_api_failure_becomes_a_stop_reason_not_a_crash():
    class Flaky(ScriptedClient):
        def create(self, **kw):
            if len(self.requests) == 1:
                self.requests.append(kw)
                raise ConnectionError("network down")
            return super().create(**kw)

    result = generate("bounce the body softly", "go2w", client=Flaky([PLAN]))
    assert not result.passed and result.stop_reason.startswith("llm_error: ConnectionError")
    assert result.transcript["calls"][-1]["error"] == "ConnectionError: network down"


def test_api_refusal_is_a_user_error(capsys, monkeypatch):
    class Unauthorized(Exception):
        status_code = 401

    class Refusing(ScriptedClient):
        def create(self, **kw):
            self.requests.append(kw)
            raise Unauthorized("invalid x-api-key")

    with pytest.raises(LLMRequestError, match="ANTHROPIC_API_KEY"):
        generate("bounce the body softly", "go2w", client=Refusing([]))
    failed = list((user_reference_dir() / "go2w" / "failed").glob("*.transcript.json"))
    assert len(failed) == 1  # the transcript of the refused run is still written

    import reference_gen.harness as harness

    monkeypatch.setattr(harness, "make_client", lambda backend, model=None: Refusing([]))
    assert mimic_main(["generate", "bounce", "--name", "Bounce"]) == 2
    assert "invalid x-api-key" in capsys.readouterr().err


def test_bad_arguments_fail_fast():
    client = ScriptedClient([])
    with pytest.raises(ValueError, match="mode"):
        generate("x", "go2w", client=client, mode="zero-shot")
    with pytest.raises(ValueError, match="configuration"):
        generate("x", "go2w", client=client, config="C9")
    with pytest.raises(ValueError, match="CamelCase"):
        generate("x", "go2w", client=client, name="front flip")
    with pytest.raises(ValueError, match="max_loops"):
        generate("x", "go2w", client=client, max_loops=-1)
    assert client.requests == []


# --------------------------------------------------------------------------- isolation


def test_generated_programs_never_execute_in_the_parent(tmp_path, monkeypatch):
    """Programs run only in the sandbox child: no exec in this process, no side effects."""
    marker_file = tmp_path / "pwned.txt"
    sneaky = GOOD + textwrap.dedent(
        """
        np.mimic_marker_5c1e = 1            # would tag the parent's numpy module
        np.set_printoptions(precision=1)    # would change the parent's numpy state
        SENTINEL_5c1e = True
        """
    )
    writer = GOOD + f"\nopen({str(marker_file)!r}, 'w').write('x')  # SENTINEL_5c1e\n"
    real_exec, real_compile = builtins.exec, builtins.compile

    def guarded_exec(code, *args, **kwargs):
        text = code if isinstance(code, str) else getattr(code, "co_filename", "")
        if "SENTINEL_5c1e" in str(text) or "trajectory_program" in str(text):
            raise AssertionError("a generated program was exec'd in the parent process")
        return real_exec(code, *args, **kwargs)

    def guarded_compile(source, filename, mode, flags=0, *args, **kwargs):
        if "SENTINEL_5c1e" in str(source) and not flags & 0x400:  # 0x400 = PyCF_ONLY_AST
            raise AssertionError("a generated program was compiled for execution in the parent")
        return real_compile(source, filename, mode, flags, *args, **kwargs)

    monkeypatch.setattr(builtins, "exec", guarded_exec)
    monkeypatch.setattr(builtins, "compile", guarded_compile)
    precision = np.get_printoptions()["precision"]
    client = ScriptedClient([PLAN, block(writer), "no file access", block(sneaky)])
    result = generate("bounce the body softly", "go2w", client=client)
    assert result.reports[0]["error"]["kind"] == "forbidden_call"
    assert result.passed  # the sneaky program is valid; it just ran elsewhere
    assert not marker_file.exists()
    assert not hasattr(np, "mimic_marker_5c1e")
    assert np.get_printoptions()["precision"] == precision


# --------------------------------------------------------------------------- CLI


def _library_prompt() -> str:
    from reference_gen.agents.llm import library_records

    records = library_records("go2w")
    assert records, "the built-in library has no go2w skill"
    return records[0].prompt


def test_cli_offline_generate_registers_an_env_id_for_new_processes(capsys):
    prompt = _library_prompt()
    code = mimic_main(
        ["generate", prompt, "--robot", "go2w", "--backend", "offline", "--name", "OfflineCopy"]
    )
    out = capsys.readouterr().out
    assert code == 0, out
    assert "plan for OfflineCopy" in out and "attempt 0" in out
    assert "MimicGo2W-OfflineCopy-v0" in out
    assert (user_reference_dir() / "go2w" / "OfflineCopy.npz").is_file()
    assert (user_reference_dir() / "go2w" / "OfflineCopy.transcript.json").is_file()
    check = (
        "import gymnasium as gym, mimic_envs; "
        "env = gym.make('MimicGo2W-OfflineCopy-v0'); env.reset(seed=0); env.close()"
    )
    proc = subprocess.run(
        [sys.executable, "-c", check],
        env=dict(os.environ),
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]


def test_cli_generate_json(capsys):
    prompt = _library_prompt()
    code = mimic_main(
        ["generate", prompt, "--backend", "offline", "--name", "JsonCopy", "--json", "--no-save"]
    )
    captured = capsys.readouterr()
    data = json.loads(captured.out)
    assert code == 0 and data["passed"] and data["skill"] == "JsonCopy"
    assert data["backend"] == "offline" and data["tokens"]["total"] == 0
    assert "attempt 0" in captured.err


def test_offline_backend_with_c5_skill_tests():
    prompt = _library_prompt()
    result = generate(prompt, "go2w", backend="offline", config="C5", save=False)
    assert result.passed and result.model == "offline-library"
    assert result.reports[0]["tests"]["skill_moves"]["passed"]
    roles = [c["role"] for c in result.transcript["calls"]]
    assert roles == ["planner", "unit_test_proposer", "coder"]


def test_cli_offline_unknown_prompt_fails_with_exit_2(capsys):
    _library_prompt()
    code = mimic_main(
        ["generate", "juggle three tennis balls while riding a unicycle", "--backend", "offline"]
    )
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("error: ") and err.count("\n") == 1
    assert "ANTHROPIC_API_KEY" in err and "--backend anthropic" in err
    with pytest.raises(OfflinePromptError):
        generate("juggle three tennis balls", "go2w", backend="offline")


def test_cli_anthropic_without_key_fails_with_exit_2(monkeypatch, capsys):
    monkeypatch.delenv("ANTHROPIC_API_KEY", raising=False)
    code = mimic_main(["generate", "do a front flip", "--robot", "go2w", "--backend", "anthropic"])
    err = capsys.readouterr().err
    assert code == 2
    assert "ANTHROPIC_API_KEY" in err and "--backend offline" in err


def test_cli_failed_generation_exits_1(monkeypatch, capsys):
    client = ScriptedClient([PLAN, block(LOW), "d", block(LOW)])
    import reference_gen.harness as harness

    monkeypatch.setattr(harness, "make_client", lambda backend, model=None: client)
    monkeypatch.setenv("ANTHROPIC_API_KEY", "sk-test-not-used")
    code = mimic_main(["generate", "bounce", "--max-loops", "1"])
    out = capsys.readouterr().out
    assert code == 1
    assert "FAILED" in out and "max_loops" in out


# --------------------------------------------------------------------------- real API


@pytest.mark.anthropic
@pytest.mark.skipif(
    not os.environ.get("ANTHROPIC_API_KEY"),
    reason="needs ANTHROPIC_API_KEY (calls the real Anthropic API)",
)
def test_real_anthropic_generates_a_simple_skill():
    result = generate(
        "stand on all four wheels and slowly bob the body up and down twice",
        "go2w",
        backend="anthropic",
        name="RealApiBob",
        max_loops=3,
    )
    assert result.tokens["input"] > 0 and result.tokens["output"] > 0
    assert result.transcript_path is not None and result.transcript_path.is_file()
    assert result.passed, result.stop_reason
    assert result.env_id == "MimicGo2W-RealApiBob-v0"
