"""The skill proposer (batches, de-duplication, generation in a thread pool) and
`mimic propose`."""

from __future__ import annotations

import json
import re
import threading

from mimic_cli.main import main as mimic_main
from reference_gen import proposer
from reference_gen.agents.llm import extract_tag, text_message
from reference_gen.agents.requests import Proposal

GOOD = """\
import math
import numpy as np

DURATION = 2.0
CYCLIC = True
AERIAL = False


def base_position(phi):
    return (0.0, 0.0, 0.40 + 0.02 * math.sin(2.0 * math.pi * phi))


def base_orientation(phi):
    return (0.0, 0.0, 0.0)


def foot_positions(phi):
    z = 0.086 - base_position(phi)[2]
    return np.array([[0.19, 0.142, z], [0.19, -0.142, z], [-0.20, 0.142, z], [-0.20, -0.142, z]])
"""


def skills_json(items):
    return "```json\n" + json.dumps(items) + "\n```"


def skill(name, tag="Passive limb-driven", aerial=False):
    return {"name": name, "prompt": f"The robot does {name}.", "tag": tag, "aerial": aerial}


class RoleClient:
    """Thread-safe fake: answers by the ``ROLE:`` line; proposer replies come from a queue."""

    def __init__(self, proposals=(), usage=(100, 40)):
        self.proposals = list(proposals)
        self.usage = usage
        self.requests: list[dict] = []
        self.lock = threading.Lock()
        self.messages = self

    def create(self, *, model, max_tokens, system, messages):
        role = system.split("\n", 1)[0].removeprefix("ROLE: ")
        user = messages[-1]["content"]
        with self.lock:
            self.requests.append({"role": role, "system": system, "user": user})
            if role == "skill_proposer":
                reply = self.proposals.pop(0) if self.proposals else skills_json([])
            elif role == "planner":
                prompt = extract_tag(user, "skill_prompt")
                reply = f"NAME: {re.sub(r'[^A-Za-z]', '', prompt.title())}\n## plan\nbob"
            elif role in ("coder", "modifier"):
                reply = f"```python\n{GOOD}```"
            else:
                reply = "looks fine"
        return text_message(reply, *self.usage)

    def of(self, role):
        return [r for r in self.requests if r["role"] == role]


def test_batches_dedupe_and_feed_earlier_proposals_back():
    client = RoleClient(
        [
            skills_json([skill("FrontFlip", aerial=True), skill("CrabWalk"), skill("Existing")]),
            skills_json([skill("crabwalk"), skill("WheelDrift", "Active wheel-driven")]),
            skills_json([skill("SideHop", "hybrid"), skill("Extra")]),
        ]
    )
    batch = proposer.propose_skills("go2w", 4, client=client, batch_size=2, existing=["Existing"])
    assert [p.name for p in batch.proposals] == ["FrontFlip", "CrabWalk", "WheelDrift", "SideHop"]
    assert [p.tag for p in batch.proposals][2:] == ["Active wheel-driven", "Hybrid"]
    assert batch.proposals[0].aerial is True
    calls = client.of("skill_proposer")
    assert len(calls) == 3 and batch.calls == 3
    assert all(c["system"].startswith("ROLE: skill_proposer\n") for c in calls)
    assert extract_tag(calls[0]["user"], "count") == "2"
    assert "Existing" in extract_tag(calls[0]["user"], "already_proposed")
    second = extract_tag(calls[1]["user"], "already_proposed")
    assert "FrontFlip" in second and "CrabWalk" in second
    third = extract_tag(calls[2]["user"], "already_proposed")
    assert "WheelDrift" in third
    assert any("duplicate" in n for n in batch.notes)
    assert batch.tokens["total"] == 3 * 140
    for axis in (
        "contact patterns",
        "base translation",
        "base rotation",
        "vertical motion",
        "limb coordination",
        "style or agility",
    ):
        assert axis in " ".join(calls[0]["system"].split())


def test_malformed_and_empty_replies_stop_after_stalls():
    client = RoleClient(["no json here", skills_json([skill("Only")]), "```json\n[]\n```", "x"])
    batch = proposer.propose_skills("go2w", 5, client=client, max_stalls=2, existing=[])
    assert [p.name for p in batch.proposals] == ["Only"]
    assert batch.calls == 4
    assert any("malformed" in n for n in batch.notes)
    assert any("only 1 unique skills" in n for n in batch.notes)


def test_generate_proposals_runs_every_skill_in_a_thread_pool():
    client = RoleClient()
    props = [
        Proposal(f"Bob{i}", f"bob the body variant {i}", "Passive limb-driven", False)
        for i in range(5)
    ]
    outcomes = proposer.generate_proposals(
        props, "go2w", client=client, concurrency=3, progress=False
    )
    assert [o.proposal.name for o in outcomes] == [p.name for p in props]
    assert all(o.passed and o.error is None for o in outcomes)
    assert {o.result.env_id for o in outcomes} == {f"MimicGo2W-Bob{i}-v0" for i in range(5)}
    assert len(client.of("planner")) == 5 and len(client.of("coder")) == 5
    summary = proposer.summarize(outcomes, 3)
    assert summary["pass_rate"] == 1.0 and summary["pass_rate_by_loop"] == [1.0] * 4
    table = proposer.format_table(outcomes)
    assert "Bob0" in table and "MimicGo2W-Bob4-v0" in table and "tokens" in table


def test_a_failing_skill_does_not_stop_the_others():
    client = RoleClient()
    proposer.generate_proposals(
        [Proposal("Taken", "bob", "Passive limb-driven", False)],
        "go2w",
        client=client,
        progress=False,
    )
    outcomes = proposer.generate_proposals(
        [
            Proposal("Taken", "bob", "Passive limb-driven", False),
            Proposal("Fresh", "bob", "Passive limb-driven", False),
        ],
        "go2w",
        client=client,
        progress=False,
    )
    assert outcomes[0].error is not None and "ReferenceExistsError" in outcomes[0].error
    assert outcomes[1].passed
    assert "error" in proposer.format_table(outcomes)


def test_cli_propose_dry_run_and_full_run(monkeypatch, tmp_path, capsys):
    client = RoleClient(
        [skills_json([skill("BobOne"), skill("BobTwo", "Active wheel-driven")])] * 2
    )
    monkeypatch.setattr(proposer, "make_client", lambda backend, model=None: client)
    out = tmp_path / "dry.json"
    code = mimic_main(["propose", "--robot", "go2w", "--n", "2", "--dry-run", "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 0
    assert "BobOne" in text and "BobTwo" in text
    data = json.loads(out.read_text())
    assert [p["name"] for p in data["proposals"]["proposals"]] == ["BobOne", "BobTwo"]
    assert not client.of("planner")

    out = tmp_path / "full.json"
    code = mimic_main(
        ["propose", "--n", "2", "--out", str(out), "--no-progress", "--concurrency", "2"]
    )
    text = capsys.readouterr().out
    assert code == 0
    assert "passed 2/2" in text and "MimicGo2W-BobTwo-v0" in text
    data = json.loads(out.read_text())
    assert data["summary"]["passed"] == 2
    assert {s["name"] for s in data["skills"]} == {"BobOne", "BobTwo"}


def test_offline_proposer_only_knows_the_library():
    from reference_gen.agents.llm import library_records

    known = {r.skill for r in library_records("go2w")}
    batch = proposer.propose_skills("go2w", 50, backend="offline", existing=[])
    assert {p.name for p in batch.proposals} <= known
    assert len(batch.proposals) == len(known)
    assert any("offline backend can only propose" in n for n in batch.notes)
    # by default registered skills are avoided: the shipped built-ins leave nothing new
    registered = proposer.propose_skills("go2w", 3, backend="offline")
    assert {p.name for p in registered.proposals}.isdisjoint(
        {e.skill for e in proposer.list_references("go2w")}
    )


# --------------------------------------------------------------------------- taxonomy


def test_proposals_carry_regime_and_category_and_the_counts_follow():
    client = RoleClient(
        [
            skills_json(
                [
                    {**skill("FrontFlip", aerial=True), "category": "Style / agility"},
                    {**skill("WheelDrift", "Active wheel-driven"), "category": "base rotation"},
                ]
            ),
            skills_json([{**skill("SideHop", "hybrid"), "category": "vertical"}, skill("Odd")]),
        ]
    )
    batch = proposer.propose_skills("go2w", 4, client=client, batch_size=2, existing=[])
    assert [(p.tag, p.category) for p in batch.proposals] == [
        ("Passive limb-driven", "Style / agility"),
        ("Active wheel-driven", "Base rotation"),
        ("Hybrid", "Vertical motion"),
        ("Passive limb-driven", None),
    ]
    counts = batch.taxonomy()
    assert counts["regimes"] == {"Active wheel-driven": 1, "Passive limb-driven": 2, "Hybrid": 1}
    assert counts["categories"]["Base rotation"] == 1 and counts["categories"]["(none)"] == 1
    assert counts["categories"]["Contact patterns"] == 0  # all six listed, zeros included
    assert batch.to_dict()["taxonomy"] == counts
    assert any("Odd: no category" in n for n in batch.notes)
    calls = client.of("skill_proposer")
    system = " ".join(calls[0]["system"].split())
    for category in ("Contact patterns", "Base translation", "Limb coordination"):
        assert f'"{category}"' in system
    assert "Proposed so far per category: Contact patterns: 0" in calls[1]["user"]
    assert "Style / agility: 1" in calls[1]["user"]
    assert "FrontFlip (Passive limb-driven; Style / agility)" in calls[1]["user"]


def test_cli_propose_prints_counts_per_regime_and_per_category(monkeypatch, tmp_path, capsys):
    client = RoleClient(
        [
            skills_json(
                [
                    {**skill("BobOne"), "category": "Vertical motion"},
                    {**skill("BobTwo", "Active wheel-driven"), "category": "Vertical motion"},
                    {**skill("SpinOne", "Active wheel-driven"), "category": "Base rotation"},
                ]
            )
        ]
    )
    monkeypatch.setattr(proposer, "make_client", lambda backend, model=None: client)
    out = tmp_path / "dry.json"
    code = mimic_main(["propose", "--n", "3", "--dry-run", "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 0
    lines = {line.split("  ")[0]: line.split() for line in text.splitlines() if "  " in line}
    header = text.splitlines()[
        [i for i, x in enumerate(text.splitlines()) if "category  " in x][-1]
    ]
    assert header.split()[:2] == ["category", "Active"]
    assert lines["Vertical motion"][-4:] == ["1", "1", "0", "2"]  # Active, Passive, Hybrid, total
    assert lines["Base rotation"][-4:] == ["1", "0", "0", "1"]
    assert lines["Contact patterns"][-4:] == ["0", "0", "0", "0"]
    assert lines["total"][-4:] == ["2", "1", "0", "3"]
    data = json.loads(out.read_text())
    assert data["proposals"]["taxonomy"]["regimes"]["Active wheel-driven"] == 2
    assert data["proposals"]["proposals"][2]["category"] == "Base rotation"


def test_generation_passes_the_aerial_flag_and_records_the_backend():
    client = RoleClient()
    props = [Proposal("HopA", "hop in place", "Passive limb-driven", True, "Vertical motion")]
    (outcome,) = proposer.generate_proposals(props, "go2w", client=client, progress=False)
    assert "marked this skill as aerial" in client.of("planner")[0]["user"]
    assert outcome.result.reference.aerial is True  # the plan says nothing: the flag decides
    assert outcome.result.backend == "custom"  # a client passed in, no backend named
    assert outcome.to_dict()["category"] == "Vertical motion"
    assert proposer.summarize([outcome], 3, "go2w")["taxonomy"]["regimes"] == {
        "Active wheel-driven": 0,
        "Passive limb-driven": 1,
        "Hybrid": 0,
    }
    assert "Vertical motion" in proposer.format_table([outcome])


def test_offline_proposer_gives_every_builtin_a_category():
    for robot in ("go2", "go2w"):
        batch = proposer.propose_skills(robot, 50, backend="offline", existing=[])
        assert batch.proposals and all(p.category for p in batch.proposals)
