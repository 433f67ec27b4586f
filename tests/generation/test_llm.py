"""LLM clients (anthropic factory, retries, token budget, offline backend) and the agents'
prompt templates and reply parsing."""

from __future__ import annotations

import random
import sys

import pytest

from mimic_envs.robots import load as load_robot
from reference_gen.agents import llm
from reference_gen.agents import requests as agents

# --------------------------------------------------------------------------- factory


def test_anthropic_backend_without_key_names_the_variable_and_the_fix(monkeypatch):
    monkeypatch.delenv("ANTHROPIC_API_KEY", raising=False)
    with pytest.raises(llm.MissingAPIKeyError) as err:
        llm.make_client("anthropic")
    msg = str(err.value)
    assert "ANTHROPIC_API_KEY" in msg and "--backend offline" in msg
    assert isinstance(err.value, ValueError)  # -> one-line CLI error, exit 2


def test_anthropic_backend_missing_package_says_what_to_install(monkeypatch):
    monkeypatch.setenv("ANTHROPIC_API_KEY", "sk-test")
    monkeypatch.setitem(sys.modules, "anthropic", None)  # makes `import anthropic` fail
    with pytest.raises(llm.MissingDependencyError, match=r"pip install 'mimicagent\[gen\]'"):
        llm.make_client("anthropic")


def test_anthropic_client_is_wrapped_with_our_retries(monkeypatch):
    pytest.importorskip("anthropic")
    monkeypatch.setenv("ANTHROPIC_API_KEY", "sk-test-not-used")
    client = llm.make_client("anthropic")
    assert isinstance(client, llm.RetryingClient)
    assert client.client.max_retries == 0  # the SDK's own retries are off: ours decide
    assert callable(client.messages.create)


def test_unknown_backend():
    with pytest.raises(ValueError, match="anthropic, offline"):
        llm.make_client("openai")


def test_model_resolution(monkeypatch):
    monkeypatch.delenv("MIMIC_MODEL", raising=False)
    assert llm.resolve_model("anthropic") == llm.DEFAULT_MODEL
    monkeypatch.setenv("MIMIC_MODEL", "claude-sonnet-5-5")
    assert llm.resolve_model("anthropic") == "claude-sonnet-5-5"
    assert llm.resolve_model("anthropic", "claude-haiku-5-5") == "claude-haiku-5-5"
    assert llm.resolve_model("offline") == llm.OFFLINE_MODEL


def test_default_model_is_known_to_the_installed_sdk():
    pytest.importorskip("anthropic")
    import typing

    from anthropic.types import Model

    known = set()
    for arg in typing.get_args(Model):
        known.update(typing.get_args(arg))
    assert llm.DEFAULT_MODEL in known


# --------------------------------------------------------------------------- retries


class Status(Exception):
    def __init__(self, status, retry_after=None):
        super().__init__(f"HTTP {status}")
        self.status_code = status
        headers = {} if retry_after is None else {"retry-after": str(retry_after)}
        self.response = type("R", (), {"headers": headers})()


class Failing:
    """Raises the queued exceptions, then answers."""

    def __init__(self, errors):
        self.errors = list(errors)
        self.calls = 0
        self.messages = self

    def create(self, **kwargs):
        self.calls += 1
        if self.errors:
            raise self.errors.pop(0)
        return llm.text_message("ok", 3, 4)


def test_retries_rate_limit_overload_and_server_errors_with_backoff():
    sleeps: list[float] = []
    inner = Failing([Status(429), Status(529), Status(500), Status(503)])
    client = llm.RetryingClient(
        inner,
        llm.RetryPolicy(max_retries=5, base_delay=1.0, max_delay=8.0),
        sleep=sleeps.append,
        rng=random.Random(0),
    )
    reply = client.messages.create(model="m", max_tokens=1, system="ROLE: x", messages=[])
    assert llm.response_text(reply) == "ok"
    assert inner.calls == 5 and len(sleeps) == 4
    for k, s in enumerate(sleeps):  # full jitter under an exponential cap
        assert 0.0 <= s <= min(8.0, 1.0 * 2**k)


def test_retry_after_header_is_honoured_and_capped():
    sleeps: list[float] = []
    inner = Failing([Status(429, retry_after=7), Status(429, retry_after=999)])
    client = llm.RetryingClient(inner, llm.RetryPolicy(max_delay=30.0), sleep=sleeps.append)
    client.messages.create(model="m", max_tokens=1, system="s", messages=[])
    assert sleeps == [7.0, 30.0]


def test_non_retryable_errors_and_exhausted_retries_raise():
    sleeps: list[float] = []
    inner = Failing([Status(400)])
    client = llm.RetryingClient(inner, sleep=sleeps.append)
    with pytest.raises(Status, match="400"):
        client.messages.create(model="m", max_tokens=1, system="s", messages=[])
    assert inner.calls == 1 and sleeps == []

    inner = Failing([Status(529)] * 5)
    seen = []
    client = llm.RetryingClient(
        inner,
        llm.RetryPolicy(max_retries=2),
        sleep=lambda s: None,
        on_retry=lambda exc, n, d: seen.append(n),
    )
    with pytest.raises(Status, match="529"):
        client.messages.create(model="m", max_tokens=1, system="s", messages=[])
    assert inner.calls == 3 and seen == [1, 2]


def test_real_sdk_errors_are_classified():
    anthropic = pytest.importorskip("anthropic")
    try:
        import httpx2 as httpx
    except ImportError:
        import httpx
    req = httpx.Request("POST", "https://api.anthropic.com/v1/messages")

    def status_error(cls, code):
        return cls("x", response=httpx.Response(code, request=req), body=None)

    assert llm.is_retryable(status_error(anthropic.RateLimitError, 429))
    assert llm.is_retryable(status_error(anthropic.InternalServerError, 529))
    assert llm.is_retryable(status_error(anthropic.InternalServerError, 500))
    assert llm.is_retryable(anthropic.APIConnectionError(request=req))
    assert llm.is_retryable(anthropic.APITimeoutError(request=req))
    assert not llm.is_retryable(status_error(anthropic.AuthenticationError, 401))
    assert not llm.is_retryable(status_error(anthropic.BadRequestError, 400))
    assert not llm.is_retryable(ValueError("bug"))


# --------------------------------------------------------------------------- budget, responses


def test_token_budget():
    budget = llm.TokenBudget(1000)
    budget.check()
    budget.add(600, 300)
    budget.check()
    budget.add(100, 0)
    with pytest.raises(llm.TokenBudgetExceeded, match="1,000 tokens used of 1,000"):
        budget.check()
    assert budget.to_dict()["total"] == 1000 and budget.calls == 2
    llm.TokenBudget(None).check()
    with pytest.raises(ValueError):
        llm.TokenBudget(0)


def test_response_text_and_usage():
    class Block:
        def __init__(self, type_, text=None):
            self.type, self.text = type_, text

    resp = type(
        "R",
        (),
        {
            "content": [Block("thinking"), Block("text", "a"), Block("text", "b")],
            "usage": type("U", (), {"input_tokens": 12, "output_tokens": 5})(),
        },
    )()
    assert llm.response_text(resp) == "ab"
    assert llm.response_usage(resp) == (12, 5)
    assert llm.response_usage(object()) == (0, 0)


# --------------------------------------------------------------------------- offline backend


def _library_record():
    records = llm.library_records("go2w")
    assert records, "the built-in library has no go2w skill"
    return records[0]


def test_offline_client_serves_the_library():
    rec = _library_record()
    from reference_gen.library import catalogue as library

    spec = load_robot("go2w")
    client = llm.make_client("offline")
    plan = client.messages.create(**agents.planner_request(rec.prompt, spec).create_kwargs("x"))
    text = llm.response_text(plan)
    assert agents.parse_plan(text).name == rec.skill
    code = client.messages.create(**agents.coder_request(rec.prompt, spec, text).create_kwargs("x"))
    assert agents.extract_python(llm.response_text(code)).strip() == (
        library.load_program(rec.robot, rec.skill).strip()
    )
    assert llm.response_usage(code) == (0, 0)


def test_offline_client_refuses_unknown_prompts():
    _library_record()
    client = llm.OfflineClient()
    req = agents.planner_request("juggle three balls on a unicycle", load_robot("go2w"))
    with pytest.raises(llm.OfflinePromptError) as err:
        client.messages.create(**req.create_kwargs("x"))
    assert "ANTHROPIC_API_KEY" in str(err.value) and "--backend anthropic" in str(err.value)
    assert isinstance(err.value, LookupError)


# --------------------------------------------------------------------------- templates


def test_every_request_builder_renders_with_its_role():
    spec = load_robot("go2w")
    reqs = [
        agents.planner_request("do a front flip", spec),
        agents.coder_request("do a front flip", spec, "NAME: FrontFlip"),
        agents.coder_request("do a front flip", spec, None),
        agents.diagnosis_request("flip", spec, "plan", "code", "FAILED", attempt=1, max_attempts=4),
        agents.modifier_request(
            "flip", spec, "plan", None, "FAILED", "fix it", next_attempt=2, max_attempts=4
        ),
        agents.skill_proposer_request(spec, 10, [("FrontFlip", "Passive limb-driven")]),
        agents.unit_test_proposer_request("flip", spec, "plan"),
        agents.coder_request("flip", spec, "plan", config="C5", skill_tests="def check_x(r): ..."),
    ]
    assert {r.role for r in reqs} == set(agents.ROLES)
    for r in reqs:
        assert r.system.startswith(f"ROLE: {r.role}\n")
        assert "{{" not in r.system and "{{" not in r.user_text
        assert r.max_tokens <= 16000  # SDK non-streaming limit
        kwargs = r.create_kwargs("m")
        assert set(kwargs) == {"model", "max_tokens", "system", "messages"}
    assert "Active wheel-driven" in reqs[5].system and "FrontFlip" in reqs[5].user_text
    assert "check_x" in reqs[-1].system


def test_go2_context_has_no_wheels():
    text = agents.robot_context(load_robot("go2"))
    assert "foot-sphere centre" in text and "wheel velocity" not in text
    req = agents.skill_proposer_request(load_robot("go2"), 3, [])
    assert "Active wheel-driven" not in req.system


def test_render_checks_placeholders():
    assert agents.render("a {{x}} b {{ y }}", x=1, y="{{z}}") == "a 1 b {{z}}"
    with pytest.raises(KeyError, match="missing"):
        agents.render("{{x}} {{y}}", x=1)
    with pytest.raises(KeyError, match="without placeholder"):
        agents.render("{{x}}", x=1, y=2)


# --------------------------------------------------------------------------- parsing


def test_extract_python():
    assert agents.extract_python("x\n```python\na = 1\n```\ny") == "a = 1\n"
    assert agents.extract_python("```py\nb = 2\n```") == "b = 2\n"
    assert agents.extract_python("```python\na = 1\n```\n```json\n{}\n```") == "a = 1\n"
    with pytest.raises(agents.ReplyFormatError, match="no ```python code block"):
        agents.extract_python("just words")
    with pytest.raises(agents.ReplyFormatError, match="untagged"):
        agents.extract_python("```\na = 1\n```")
    with pytest.raises(agents.ReplyFormatError, match="2 ```python blocks"):
        agents.extract_python("```python\na\n```\n```python\nb\n```")
    with pytest.raises(agents.ReplyFormatError, match="not closed"):
        agents.extract_python("```python\na = 1\n")
    with pytest.raises(agents.ReplyFormatError, match="empty"):
        agents.extract_python("```python\n\n```")


def test_plan_names():
    assert agents.parse_plan("NAME: FrontFlip\n...").name == "FrontFlip"
    assert agents.parse_plan("**NAME:** side flip left\n").name == "SideFlipLeft"
    assert agents.parse_plan("# Plan\nname: `CrabWalk`\n").name == "CrabWalk"
    assert agents.parse_plan("no name").name is None
    assert agents.name_from_prompt("The robot performs a full forward flip") == "ForwardFlip"
    assert agents.name_from_prompt("!!!") == "Skill"


def test_parse_proposals():
    text = (
        '```json\n[{"name": "wheel drift", "prompt": "Drift in a circle.", "tag": "active",'
        ' "category": "base rotation", "aerial": false}, {"name": "Hop", "prompt": "", "tag": "x"},'
        ' {"name": "BackFlip", "prompt": "Flip back.", "tag": "Passive limb-driven",'
        ' "category": "Style/agility", "aerial": true},'
        ' {"name": "Pose", "prompt": "Strike a pose.", "tag": "passive", "category": "mood"}]\n```'
    )
    props, problems = agents.parse_proposals(text, "go2w")
    assert [p.name for p in props] == ["WheelDrift", "BackFlip", "Pose"]
    assert props[0].tag == "Active wheel-driven" and props[1].aerial is True
    assert [p.category for p in props] == ["Base rotation", "Style / agility", None]
    assert props[0].to_dict()["category"] == "Base rotation" and props[0].regime == props[0].tag
    assert len(problems) == 2  # the entry without a prompt, the unknown category
    assert any("'mood' is not one of the six" in p for p in problems)
    with pytest.raises(agents.ReplyFormatError):
        agents.parse_proposals('```json\n{"a": 1}\n```', "go2w")


def test_plan_aerial_from_the_line_or_the_sub_phase_table():
    assert agents.parse_plan("NAME: Hop\nAERIAL: yes\n").aerial is True
    assert agents.parse_plan("NAME: Walk\n**AERIAL:** `no`\n").aerial is False
    assert agents.parse_plan("- CYCLIC: True, AERIAL: False (no flight)").aerial is False
    table = (
        "| phi | name | **FL** | FR | RL | RR | what happens |\n"
        "|---|---|---|---|---|---|---|\n"
        "| 0-0.5 | push | stance | stance | stance | stance | crouch |\n"
        "| 0.5-0.7 | {row} |\n"
    )
    flight = table.format(row="flight | air | air | air | air | tuck")
    assert agents.parse_plan(flight).aerial is True
    trot = table.format(row="step | swing | stance | stance | swing | diagonal pair")
    assert agents.parse_plan(trot).aerial is False
    assert agents.parse_plan("NAME: X\nno table, no line").aerial is None
    assert agents.plan_aerial("AERIAL: no\n" + flight) is False  # the line wins


def test_unclosed_python_block_keeps_its_code_and_knows_why():
    text = "Note.\n```python\nA = 1\nB = 2\n"
    with pytest.raises(agents.UnclosedBlockError) as info:
        agents.extract_python(text, "end_turn")
    assert info.value.body == "A = 1\nB = 2\n" and info.value.complete is True
    assert "the reply itself is complete" in str(info.value)
    with pytest.raises(agents.UnclosedBlockError, match="max_tokens") as info:
        agents.extract_python(text, "max_tokens")
    assert info.value.complete is False
    with pytest.raises(agents.UnclosedBlockError, match="may have been cut off") as info:
        agents.extract_python(text)
    assert info.value.complete is None


def test_revised_plan_is_split_from_the_modifier_reply():
    reply = "Changed.\n<revised_plan>\nNAME: X\nAERIAL: no\n</revised_plan>\n```python\na = 1\n```"
    plan, rest = agents.split_revised_plan(reply)
    assert plan == "NAME: X\nAERIAL: no" and "<revised_plan>" not in rest
    assert agents.extract_python(rest) == "a = 1\n"
    assert agents.split_revised_plan("```python\na = 1\n```") == (None, "```python\na = 1\n```")
    assert agents.reply_name("NAME: SoftHop\n```python\nNAME = 1\n```") == "SoftHop"
    assert agents.reply_name("```python\n# NAME: Hidden\n```") is None
