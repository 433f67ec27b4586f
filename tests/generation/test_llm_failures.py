"""LLM failures end a run with a clear reason: API errors by status, refusals, empty and
truncated replies, retries (announced, bounded), credentials, and the skill proposer."""

from __future__ import annotations

import io
import json

import pytest
from test_proposer import RoleClient, skill, skills_json

from reference_gen import proposer
from reference_gen.agents import llm
from reference_gen.agents import requests as agents
from reference_gen.agents.calls import (
    LLMCallFailed,
    LLMRefusal,
    LLMRequestError,
    RunState,
    describe_api_error,
)
from reference_gen.agents.llm_types import Message, TextBlock, Usage, text_message
from reference_gen.agents.replies import ReplyFormatError, extract_python, mark_cut_off


def api_error(status: int, message: str = "boom", name: str = "APIStatusError"):
    """An SDK-like status error: ``status_code`` and the API's JSON ``body``."""
    cls = type(name, (Exception,), {"status_code": status})
    exc = cls(f"Error code: {status} - {message}")
    exc.body = {"type": "error", "error": {"type": "x", "message": message}}
    return exc


class Script:
    """``messages.create`` answering from a list: a reply text, a Message or an exception."""

    def __init__(self, items):
        self.items = list(items)
        self.messages = self
        self.sent = 0

    def create(self, **kwargs):
        self.sent += 1
        item = self.items.pop(0)
        if isinstance(item, BaseException):
            raise item
        return item if isinstance(item, Message) else text_message(item, 10, 5)


def run_state(items) -> RunState:
    return RunState(Script(items), "m", llm.TokenBudget(), [], None)


REQUEST = agents.Request("coder", "sys", ({"role": "user", "content": "hi"},), 100)


# --------------------------------------------------------------------------- status mapping


@pytest.mark.parametrize(
    ("status", "hint"),
    [
        (401, "check the API key (ANTHROPIC_API_KEY or ANTHROPIC_AUTH_TOKEN)"),
        (403, "check the API key"),
        (404, "check the model name (--model / MIMIC_MODEL)"),
        (400, "the request was rejected: prompt is too long"),
        (413, "the request was rejected: prompt is too long"),
    ],
)
def test_a_refusal_on_the_first_call_is_a_request_error_with_a_hint_by_status(status, hint):
    run = run_state([api_error(status, "prompt is too long")])
    with pytest.raises(LLMRequestError) as err:
        run.call(REQUEST)
    assert hint in str(err.value) and "coder request" in str(err.value)
    if status in (400, 413):
        assert "ANTHROPIC_API_KEY" not in str(err.value)
    assert run.calls[0]["error"].startswith("APIStatusError")


@pytest.mark.parametrize("status", [400, 401, 404, 413])
def test_a_refusal_after_a_successful_call_stops_the_run_instead(status):
    run = run_state(["fine", api_error(status, "prompt is too long")])
    run.call(REQUEST)
    with pytest.raises(LLMCallFailed) as err:
        run.call(REQUEST)
    assert not isinstance(err.value, LLMRequestError)
    assert f"APIStatusError {status}" in str(err.value)


def test_the_line_of_a_retried_failure_says_how_long_it_tried():
    exc = api_error(529, "Overloaded", "OverloadedError")
    exc.add_note("gave up after 7 tries in 41 s")
    line = describe_api_error(exc, "modifier request")
    assert line == (
        "OverloadedError 529: Overloaded (gave up after 7 tries in 41 s) on the modifier "
        "request; the API is busy or failing; try again later"
    )


# --------------------------------------------------------------------------- replies


def test_a_refusal_stops_the_run_with_its_own_reason_and_counts_the_tokens():
    refused = Message(content=[], usage=Usage(7, 0), stop_reason="refusal")
    run = run_state([refused])
    with pytest.raises(LLMRefusal, match="declined the coder request"):
        run.call(REQUEST)
    assert isinstance(LLMRefusal("x"), LLMCallFailed)  # the harness's llm_error stop
    assert run.tokens()["input"] == 7 and run.calls[0]["stop_reason"] == "refusal"


def test_an_empty_reply_has_its_own_message():
    with pytest.raises(ReplyFormatError, match=r"the reply is empty \(stop_reason 'end_turn'\)"):
        extract_python("  \n", "end_turn")
    with pytest.raises(ReplyFormatError, match="no ```python code block"):
        extract_python("just prose", "end_turn")


def test_a_reply_cut_off_at_max_tokens_is_marked():
    assert mark_cut_off("plan", "end_turn", "plan") == "plan"
    marked = mark_cut_off("plan text", "max_tokens", "plan")
    assert marked.startswith("plan text") and "this plan was cut off at the max_tokens" in marked


# --------------------------------------------------------------------------- retries


class Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now

    def sleep(self, s):
        self.now += s


def test_retries_stop_once_the_elapsed_time_would_pass_the_limit():
    clock = Clock()
    overloaded = [api_error(529, "Overloaded", "OverloadedError") for _ in range(10)]
    seen = []
    client = llm.RetryingClient(
        Script(overloaded),
        llm.RetryPolicy(max_retries=9, base_delay=10.0, max_delay=10.0, max_elapsed_s=25.0),
        sleep=clock.sleep,
        clock=clock,
        on_retry=lambda exc, n, d: seen.append(n),
        rng=type("Max", (), {"uniform": staticmethod(lambda a, b: b)})(),
    )
    with pytest.raises(Exception, match="Overloaded") as err:
        client.messages.create()
    assert seen == [1, 2]  # waits of 10 s at 0 and 10 s; the third would end at 30 s > 25 s
    assert err.value.__notes__ == ["gave up after 3 tries in 20 s"]


def test_a_first_try_that_hit_the_request_time_out_is_retried_once():
    clock = Clock()

    class Hangs(Script):  # every try runs into the 600 s request time-out
        def create(self, **kwargs):
            clock.now += 600.0
            return super().create(**kwargs)

    timeout = type("APITimeoutError", (Exception,), {})
    script = Hangs([timeout("Request timed out."), timeout("Request timed out.")])
    client = llm.RetryingClient(script, llm.RetryPolicy(), sleep=clock.sleep, clock=clock,
                                rng=type("Min", (), {"uniform": staticmethod(lambda a, b: a)})())  # fmt: skip
    with pytest.raises(Exception, match="timed out") as err:
        client.messages.create()
    assert script.sent == 2  # the default 600 s limit equals the time-out: one retry still runs
    assert err.value.__notes__ == ["gave up after 2 tries in 1200 s"]


def test_the_retry_printer_names_the_call_status_and_wait():
    out = io.StringIO()
    printer = llm.retry_printer(out)
    with llm.calling("planner"):
        printer(api_error(529, name="OverloadedError"), 2, 3.25)
    printer(ConnectionError("down"), 1, 0.5)
    assert out.getvalue().splitlines() == [
        "LLM planner call: 529 OverloadedError; retry 2/6 in 3.2 s",
        "LLM API call: ConnectionError; retry 1/6 in 0.5 s",
    ]


def test_run_state_labels_its_calls_for_the_retry_lines():
    labels = []

    class Labelled(Script):
        def create(self, **kwargs):
            labels.append(llm.current_call())
            return super().create(**kwargs)

    RunState(Labelled(["ok"]), "m", llm.TokenBudget(), [], None).call(REQUEST)
    assert labels == ["coder"] and llm.current_call() is None


# --------------------------------------------------------------------------- credentials


def test_an_auth_token_is_accepted_and_the_notifier_reaches_the_client(monkeypatch):
    pytest.importorskip("anthropic")
    monkeypatch.delenv("ANTHROPIC_API_KEY", raising=False)
    monkeypatch.setenv("ANTHROPIC_AUTH_TOKEN", "tok-xyz")

    def notify(exc, n, d):
        return None

    with llm.notify_retries(notify):
        client = llm.make_client("anthropic")
    assert client.client.auth_token == "tok-xyz" and client.on_retry is notify
    assert llm.make_client("anthropic").on_retry is None
    monkeypatch.delenv("ANTHROPIC_AUTH_TOKEN")
    with pytest.raises(llm.MissingAPIKeyError, match="ANTHROPIC_API_KEY is not set"):
        llm.make_client("anthropic")


# --------------------------------------------------------------------------- proposer


class ProposerScript(RoleClient):
    """RoleClient whose proposer answers may be exceptions or Messages."""

    def create(self, *, model, max_tokens, system, messages):
        item = self.proposals[0] if self.proposals else None
        if isinstance(item, BaseException):
            self.proposals.pop(0)
            self.requests.append({"role": "skill_proposer", "user": messages[-1]["content"]})
            raise item
        if isinstance(item, Message):
            self.proposals.pop(0)
            self.requests.append({"role": "skill_proposer", "user": messages[-1]["content"]})
            return item
        return super().create(model=model, max_tokens=max_tokens, system=system, messages=messages)


def test_a_proposer_refused_on_its_first_call_raises_a_request_error():
    client = ProposerScript([api_error(401, "invalid x-api-key", "AuthenticationError")])
    with pytest.raises(LLMRequestError, match="invalid x-api-key"):
        proposer.propose_skills("go2w", 3, client=client, existing=[])


def test_a_proposer_failure_after_retries_keeps_the_proposals_so_far():
    client = ProposerScript(
        [
            skills_json([skill("SideHop"), skill("SlowSpin")]),
            api_error(529, "Overloaded", "OverloadedError"),
        ]
    )
    batch = proposer.propose_skills("go2w", 4, client=client, batch_size=2, existing=[])
    assert [p.name for p in batch.proposals] == ["SideHop", "SlowSpin"]
    assert batch.error.startswith("call 2 failed: OverloadedError 529: Overloaded")
    assert "kept the 2 proposal(s)" in batch.error
    assert batch.calls == 2 and batch.tokens["total"] == 140
    assert not any("brought nothing new" in n for n in batch.notes)
    assert batch.to_dict()["error"] == batch.error


def test_a_cut_off_proposer_reply_asks_for_fewer_skills_and_says_why():
    cut = Message(
        content=[TextBlock('```json\n[{"name": "SideHop", "prompt": "hop')],
        usage=Usage(100, 40),
        stop_reason="max_tokens",
    )
    client = ProposerScript([cut, skills_json([skill("SideHop"), skill("SlowSpin")])])
    batch = proposer.propose_skills("go2w", 4, client=client, batch_size=4, existing=[])
    first, second = client.requests[0]["user"], client.requests[1]["user"]
    assert "could not be used" not in first
    assert "Your previous reply could not be used" in second and "max_tokens" in second
    assert second != first
    assert any("asking for 2 skill(s) per call" in n for n in batch.notes)
    assert [p.name for p in batch.proposals][:2] == ["SideHop", "SlowSpin"]


def test_the_proposer_summary_json_names_the_model(tmp_path):
    batch = proposer.propose_skills(
        "go2w", 1, client=RoleClient([skills_json([skill("Bob")])]), existing=[], model="m1"
    )
    path = proposer.write_summary({"proposals": batch.to_dict()}, tmp_path / "s.json")
    assert json.loads(path.read_text())["proposals"]["model"] == "m1"


# --------------------------------------------------------------------------- harness side


class CutPlanClient(RoleClient):
    """The planner's reply is cut off at max_tokens; the others as RoleClient's."""

    def create(self, *, model, max_tokens, system, messages):
        reply = super().create(model=model, max_tokens=max_tokens, system=system, messages=messages)
        if system.startswith("ROLE: planner"):
            return Message(content=reply.content, usage=reply.usage, stop_reason="max_tokens")
        return reply


def test_a_plan_cut_off_at_max_tokens_is_marked_for_the_coder():
    from reference_gen.harness import generate

    client = CutPlanClient()
    result = generate("bob the body", "go2w", client=client, save=False)
    assert "this plan was cut off at the max_tokens limit" in client.of("coder")[0]["user"]
    assert "cut off" in result.plan


def test_a_refused_run_names_its_transcript_on_the_error():
    from reference_gen.harness import generate

    class Refusing(RoleClient):
        def create(self, **kwargs):
            raise api_error(401, "invalid x-api-key", "AuthenticationError")

    with pytest.raises(LLMRequestError) as err:
        generate("bob the body", "go2w", client=Refusing())
    path = err.value.transcript_path
    assert path is not None and path.name.endswith(".transcript.json") and path.is_file()
