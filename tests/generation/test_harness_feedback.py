"""What the harness tells the agents and records: the plan-decided AERIAL, unclosed code
blocks in complete replies, revised plans, the backend of a caller's client and direct-mode
skill names. Every LLM call goes through a scripted client."""

from __future__ import annotations

import json
import textwrap

from mimic_envs.references import load, user_reference_dir
from reference_gen import generate
from reference_gen.agents.llm_types import Message, TextBlock, Usage

GOOD = textwrap.dedent(
    """
    import math
    import numpy as np

    DURATION = 2.0
    CYCLIC = True
    AERIAL = False
    HEIGHT = 0.40  # m, trunk centre
    LIFT = 0.0  # m, wheel clearance
    WHEEL_RADIUS = 0.086


    def base_position(phi):
        return (0.0, 0.0, HEIGHT + 0.02 * math.sin(2.0 * math.pi * phi))


    def base_orientation(phi):
        return (0.0, 0.0, 0.0)


    def foot_positions(phi):
        z = WHEEL_RADIUS + LIFT - base_position(phi)[2]
        return np.array([[0.19, 0.142, z], [0.19, -0.142, z], [-0.20, 0.142, z], [-0.20, -0.142, z]])
    """
).lstrip("\n")
"""A gentle body bob on Go2-W that passes every C4 test."""

LOW = GOOD.replace("HEIGHT = 0.40", "HEIGHT = 0.05")
HOVER = GOOD.replace("AERIAL = False", "AERIAL = True").replace("LIFT = 0.0", "LIFT = 0.05")
"""Every wheel 5 cm up in every frame, declared AERIAL to dodge the air-time test."""


def block(source: str) -> str:
    return f"Here is the program.\n\n```python\n{source}```\n"


def plan(aerial: str | None = "no", name: str = "SoftBounce", body: str = "Bob the body.") -> str:
    line = f"AERIAL: {aerial}\n" if aerial is not None else ""
    return f"NAME: {name}\n{line}\n## Intent and stability strategy\n{body}\n"


class Client:
    """Scripted replies in order; a reply is text or (text, stop_reason)."""

    def __init__(self, replies):
        self.replies = list(replies)
        self.requests: list[dict] = []
        self.messages = self

    def create(self, *, model, max_tokens, system, messages):
        self.requests.append({"system": system, "user": messages[-1]["content"]})
        reply = self.replies.pop(0)
        text, stop = reply if isinstance(reply, tuple) else (reply, "end_turn")
        return Message([TextBlock(text)], Usage(100, 50), model, stop)

    @property
    def roles(self) -> list[str]:
        return [r["system"].split("\n", 1)[0].removeprefix("ROLE: ") for r in self.requests]

    def user(self, i: int) -> str:
        return self.requests[i]["user"]


# --------------------------------------------------------------------------- AERIAL


def test_program_aerial_that_disagrees_with_the_plan_is_overridden_and_reported():
    client = Client([plan("no"), block(HOVER), "1. Symptom: hovering.", block(GOOD)])
    result = generate("bounce the body softly", "go2w", client=client)
    assert result.passed and result.passed_at_loop == 1
    first = result.reports[0]["tests"]["feet_air_time"]
    assert not first["passed"] and "skipped" not in first["message"]  # the test ran
    diagnosis = client.user(2)
    assert client.roles[2] == "diagnosis"
    assert "AERIAL mismatch: the program sets AERIAL = True" in diagnosis
    assert "feet_air_time test was run, not skipped" in diagnosis
    assert "AERIAL mismatch" in client.user(3)  # the modifier reads the same report
    attempts = result.transcript["attempts"]
    assert attempts[0]["aerial"] == {"used": False, "source": "plan", "program": True}
    assert attempts[1]["aerial"] == {"used": False, "source": "plan", "program": False}


def test_the_same_hovering_program_passes_when_nothing_but_the_program_decides():
    client = Client([block(HOVER)])
    result = generate("bounce the body softly", "go2w", client=client, mode="direct")
    assert result.passed  # no plan, no proposer flag: the program's AERIAL counts (paper)
    assert result.reports[0]["tests"]["feet_air_time"]["message"].startswith("skipped")
    assert result.transcript["attempts"][0]["aerial"]["source"] == "program"


def test_plan_with_flight_phases_makes_the_reference_aerial():
    table = (
        "## Sub-phases\n| phi | name | FL | FR | RL | RR | what happens |\n"
        "|---|---|---|---|---|---|---|\n"
        "| 0-0.4 | crouch | stance | stance | stance | stance | load |\n"
        "| 0.4-0.6 | flight | air | air | air | air | ballistic |\n"
        "| 0.6-1 | land | stance | stance | stance | stance | absorb |\n"
    )
    client = Client([plan(None, body=table), block(GOOD)])
    result = generate("bounce the body softly", "go2w", client=client, save=False)
    assert result.passed
    assert result.reference.aerial is True  # from the plan's table, not the program
    assert result.reference.meta["aerial_source"] == "plan"
    assert result.transcript["plans"][0]["aerial"] is True


def test_the_proposer_flag_reaches_the_planner_and_decides_without_an_aerial_line():
    client = Client([plan(None), block(GOOD)])
    result = generate("bounce the body softly", "go2w", client=client, aerial=True, save=False)
    assert "marked this skill as aerial" in client.user(0)
    assert result.reference.aerial is True
    assert result.transcript["attempts"][0]["aerial"] == {
        "used": True,
        "source": "proposer",
        "program": False,
    }
    # a plan that states AERIAL wins over the flag
    client = Client([plan("no"), block(GOOD)])
    result = generate("bounce the body softly", "go2w", client=client, aerial=True, save=False)
    assert result.reference.aerial is False


# --------------------------------------------------------------------------- unclosed blocks


def test_unclosed_block_in_a_complete_reply_reaches_the_diagnosis_with_its_program():
    unclosed = f"Here it is.\n\n```python\n{LOW}"  # no closing fence, turn ended normally
    client = Client([plan(), (unclosed, "end_turn"), "1. close the block", block(GOOD)])
    result = generate("bounce the body softly", "go2w", client=client)
    assert result.passed and result.passed_at_loop == 1
    assert result.reports[0]["error"]["kind"] == "reply_format"
    diagnosis = client.user(2)
    assert "HEIGHT = 0.05" in diagnosis  # the unclosed program itself
    assert "no usable code block" not in diagnosis
    assert "the reply itself is complete" in diagnosis
    assert "ended its turn normally (stop_reason 'end_turn')" in diagnosis
    assert "HEIGHT = 0.05" in client.user(3)  # and the modifier revises it
    attempt = result.transcript["attempts"][0]
    assert attempt["program"] is None and attempt["unclosed_program"] == LOW
    assert attempt["stop_reason"] == "end_turn"


def test_unclosed_block_cut_off_at_max_tokens_says_so():
    cut = f"```python\n{LOW[:200]}"
    client = Client([plan(), (cut, "max_tokens"), "1. shorter", block(GOOD)])
    result = generate("bounce the body softly", "go2w", client=client, save=False)
    assert result.passed
    assert "cut off at the max_tokens limit" in client.user(2)
    assert "incomplete" in client.user(2)


# --------------------------------------------------------------------------- revised plans


def test_transcript_and_reference_record_the_plan_the_final_program_follows():
    first = plan("no", body="Bob the body 2 cm at 0.05 m height.")
    revised = plan("no", body="Bob the body 2 cm at 0.40 m height: the trunk was too low.")
    modifier = (
        "I raised the trunk, which changes the plan.\n\n"
        f"<revised_plan>\n{revised}</revised_plan>\n\n{block(GOOD)}"
    )
    client = Client([first, block(LOW), "1. raise the trunk", modifier])
    result = generate("bounce the body softly", "go2w", client=client)
    assert result.passed and result.passed_at_loop == 1
    assert result.plan == revised.strip()
    data = json.loads((user_reference_dir() / "go2w" / "SoftBounce.transcript.json").read_text())
    assert data["plan"] == revised.strip() and data["plan_version"] == 1
    assert [(p["source"], p["attempt"]) for p in data["plans"]] == [
        ("planner", None),
        ("modifier", 1),
    ]
    assert data["plans"][0]["text"] == first.strip()
    assert [a["plan_version"] for a in data["attempts"]] == [0, 1]
    assert load("go2w", "SoftBounce").meta["plan"] == revised.strip()
    # the modifier is told how to revise the plan; the first loop's requests carry the first plan
    assert "<revised_plan>" in client.requests[3]["system"]
    assert "0.05 m height" in client.user(2)


def test_a_revised_plan_that_adds_flight_changes_how_the_next_program_is_checked():
    revised = plan("yes", body="Hover: the wheels leave the ground for the whole motion.")
    modifier = f"<revised_plan>\n{revised}</revised_plan>\n{block(HOVER)}"
    client = Client([plan("no"), block(HOVER), "1. the plan is wrong: it hovers", modifier])
    result = generate("hover above the ground", "go2w", client=client, save=False)
    assert not result.reports[0]["passed"] and result.passed_at_loop == 1
    assert result.reports[1]["tests"]["feet_air_time"]["message"].startswith("skipped")
    assert result.transcript["attempts"][1]["aerial"]["source"] == "plan"
    assert result.plan == revised.strip()


def test_without_a_revision_the_planner_plan_stays():
    client = Client([plan(), block(LOW), "1. raise it", block(GOOD)])
    result = generate("bounce the body softly", "go2w", client=client, save=False)
    assert result.passed and result.plan == plan().strip()
    assert len(result.transcript["plans"]) == 1


# --------------------------------------------------------------------------- backend and names


def test_a_callers_client_is_recorded_as_custom():
    result = generate("bounce the body softly", "go2w", client=Client([plan(), block(GOOD)]))
    assert result.backend == "custom" and result.transcript["backend"] == "custom"
    assert load("go2w", "SoftBounce").meta["backend"] == "custom"
    named = generate(
        "bounce the body softly",
        "go2w",
        client=Client([plan(), block(GOOD)]),
        backend="anthropic",
        save=False,
    )
    assert named.backend == "anthropic"  # a caller that names its client's backend


def test_direct_mode_names_the_skill_from_the_coders_name_line():
    reply = "NAME: SoftBodyBob\n\nA gentle bob.\n\n" + block(GOOD)
    client = Client([reply])
    result = generate(
        "the wheeled quadruped gently bobs its body up and down twice and then stops",
        "go2w",
        client=client,
        mode="direct",
    )
    assert result.passed and result.skill == "SoftBodyBob"
    assert result.env_id == "MimicGo2W-SoftBodyBob-v0"
    assert "NAME:" in client.user(0)
    # without a NAME line: the content words of the prompt's first clause, not its first words
    result = generate(
        "the wheeled quadruped performs a full forward flip and lands upright on all four wheels",
        "go2w",
        client=Client([block(GOOD)]),
        mode="direct",
        save=False,
    )
    assert result.skill == "ForwardFlip"
