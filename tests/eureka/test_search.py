"""Eureka's search loop with a scripted reward writer and a fake trainer."""

from __future__ import annotations

import dataclasses
import json
import re

import numpy as np
import pytest

from mimic_envs import robots
from reference_gen.agents.llm_types import text_message
from reference_gen.eureka.human_rewards import human_reward
from reference_gen.eureka.offline_writer import OfflineRewardWriter, vary_weights
from reference_gen.eureka.replay import standing_still
from reference_gen.eureka.reward_runner import SandboxRewardRunner, evaluate_rollout
from reference_gen.eureka.search import SearchConfig, run_search
from reference_gen.eureka.training import CandidateTraining, TrainingBudget

PROGRAM = """\
import numpy as np

TARGET_SPEED = {speed}


def compute_reward(s):
    speed = np.exp(-(s.base_lin_vel_b[:, 0] - TARGET_SPEED) ** 2 / 0.25)
    upright = -0.1 * np.sum(s.projected_gravity[:, :2] ** 2, axis=1)
    return speed + upright, {{"speed": speed, "upright": upright}}
"""


def reply(speed: float) -> str:
    return f"A speed-tracking reward.\n\n```python\n{PROGRAM.format(speed=speed)}```\n"


class ScriptedClient:
    """Answers each request with the next scripted reply; remembers every request."""

    def __init__(self, replies, input_tokens=100, output_tokens=50):
        self.replies = list(replies)
        self.requests = []
        self.usage = (input_tokens, output_tokens)
        self.messages = self

    def create(self, **kwargs):
        self.requests.append(kwargs)
        return text_message(self.replies.pop(0), *self.usage)


def moving(speed: float, steps: int = 50):
    """Standing still, but gliding forward at ``speed``: what the fake policy does."""
    stand = standing_still(robots.load("go2"), steps)
    v = np.zeros_like(stand.base_lin_vel)
    v[..., 0] = speed
    pos = np.array(stand.base_pos)
    pos[..., 0] = speed * stand.time
    return dataclasses.replace(
        stand, base_pos=pos, base_lin_vel=v, base_lin_vel_b=v, label="policy"
    )


class FakeTrainer:
    """'Learns' to move at the program's TARGET_SPEED, reaching it at the last checkpoint;
    the component statistics are the program's real components on those rollouts."""

    def __init__(self, sandbox):
        self.sandbox = sandbox
        self.trained = []

    def __call__(self, source: str, budget: TrainingBudget) -> CandidateTraining:
        self.trained.append(source)
        target = float(re.search(r"TARGET_SPEED = ([0-9.]+)", source).group(1))
        runner = SandboxRewardRunner(source, sandbox=self.sandbox)
        steps = budget.checkpoint_steps()
        returns, components = [], {}
        for c in range(len(steps)):
            rewards = evaluate_rollout(runner, moving(target * (c + 1) / len(steps)))
            returns.append(rewards.total)
            for k, v in rewards.components.items():
                components.setdefault(k, []).append(float(v.mean()))
        return CandidateTraining(
            checkpoints=tuple(steps),
            episode_return=tuple(returns),
            components={k: tuple(v) for k, v in components.items()},
            final_rollout=moving(target),
            env_steps=budget.env_steps,
        )


def config(tmp_path, **kw):
    base = dict(
        robot="go2",
        skill="Trot",
        samples=2,
        iterations=2,
        max_retries=1,
        budget=TrainingBudget(env_steps=1000, checkpoints=3),
        out_dir=tmp_path,
        model="scripted",
    )
    return SearchConfig(**(base | kw))


def test_one_iteration_keeps_the_better_candidate_and_reflects_on_it(tmp_path, sandbox):
    client = ScriptedClient([reply(0.2), reply(0.6), reply(0.5), reply(0.3)])
    trainer = FakeTrainer(sandbox)
    result = run_search(config(tmp_path), client, trainer, sandbox=sandbox)

    first = result.iterations[0]
    assert [c.ok for c in first.candidates] == [True, True]
    assert first.best is first.candidates[1]  # 0.6 m/s beats 0.2 m/s on the trot fitness
    assert first.best.fitness.value == pytest.approx(0.6, abs=0.02)
    assert result.best.source == PROGRAM.format(speed=0.6)

    # every request is the reward writer's; the first holds the task and the step view
    assert all(r["system"].startswith("ROLE: reward_writer") for r in client.requests)
    user0 = client.requests[0]["messages"][0]["content"]
    assert (
        "trots forward at 0.6 m/s" in user0 and "s.base_lin_vel_b (N, 3, m/s, body frame)" in user0
    )
    # the next iteration's request: first user message, the best reply, the reflection
    nxt = client.requests[2]["messages"]
    assert [m["role"] for m in nxt] == ["user", "assistant", "user"]
    assert nxt[0]["content"] == user0 and nxt[1]["content"] == reply(0.6)
    reflection = nxt[2]["content"]
    assert "task fitness: 0.6" in reflection and "success: yes" in reflection
    stats = first.best.training.component_stats()
    for name in ("speed", "upright", "episode_return"):
        line = next(x for x in reflection.splitlines() if x.startswith(f"{name}: ["))
        assert "max" in line and "mean" in line and "min" in line and "trend" in line
    speed = stats["speed"]
    assert f"max {speed.max:.4g}, mean {speed.mean:.4g}" in reflection
    assert speed.trend > 0 and "(rising)" in reflection

    # tokens are summed over every call
    assert result.tokens == {"input": 400, "output": 200, "total": 600, "calls": 4}
    assert sum(it.tokens for it in result.iterations) == 600
    assert first.candidates[0].tokens == {"input": 100, "output": 50, "total": 150}


def test_the_run_folder_holds_every_candidate(tmp_path, sandbox):
    client = ScriptedClient([reply(0.2), reply(0.6)])
    result = run_search(
        config(tmp_path, iterations=1), client, FakeTrainer(sandbox), sandbox=sandbox
    )
    run = result.run_dir
    assert run.parent == tmp_path and run.name.startswith("go2-Trot-")
    for index, speed in ((0, 0.2), (1, 0.6)):
        cand = run / "iter_00" / f"cand_{index:02d}"
        assert (cand / "program.py").read_text() == PROGRAM.format(speed=speed)
        saved = json.loads((cand / "result.json").read_text())
        assert saved["fitness"]["value"] == pytest.approx(speed, abs=0.02)
        assert saved["tokens"]["total"] == 150
        assert [p["env_steps"] for p in saved["training"]["curve"]] == [333, 667, 1000]
        assert set(saved["training"]["components"]["speed"]) == {
            "values",
            "mean",
            "max",
            "min",
            "trend",
        }
    assert (run / "best_program.py").read_text() == PROGRAM.format(speed=0.6)
    summary = json.loads((run / "summary.json").read_text())
    assert summary["tokens"]["total"] == 300 and summary["iterations"][0]["best"] == {
        "index": 1,
        "retry": 0,
    }
    assert len(json.loads((run / "transcript.json").read_text())["calls"]) == 2
    assert not list(run.rglob("*.tmp"))
    # a second search never reuses the folder
    again = run_search(
        config(tmp_path, iterations=1),
        ScriptedClient([reply(0.2), reply(0.6)]),
        FakeTrainer(sandbox),
        sandbox=sandbox,
        clock=None,
    )
    assert again.run_dir != run


def test_failed_candidates_count_and_are_retried_with_the_error(tmp_path, sandbox):
    forbidden = (
        "```python\nimport os\n\ndef compute_reward(s):\n    return s.time, {'t': s.time}\n```"
    )
    # round 0 samples both slots, round 1 retries both failures with their errors
    client = ScriptedClient(["I forgot the code block.", forbidden, reply(0.3), forbidden])
    trainer = FakeTrainer(sandbox)
    result = run_search(config(tmp_path, iterations=1), client, trainer, sandbox=sandbox)
    cands = result.iterations[0].candidates
    assert [(c.index, c.retry, c.ok) for c in cands] == [
        (0, 0, False),
        (0, 1, True),
        (1, 0, False),
        (1, 1, False),
    ]
    assert cands[0].error["stage"] == "reply" and cands[2].error["stage"] == "validation"
    assert "`import os` is not allowed" in cands[2].error["message"]
    assert result.iterations[0].failed == 3
    assert len(trainer.trained) == 1  # refused programs are never trained
    retry = client.requests[2]["messages"]
    assert (
        retry[1]["content"] == "I forgot the code block."
        and "```python block" in retry[2]["content"]
    )
    assert "`import os` is not allowed" in client.requests[3]["messages"][2]["content"]


def test_parallel_training_gives_the_same_search(tmp_path, sandbox):
    replies = [reply(0.2), reply(0.6), reply(0.4)]
    serial = run_search(config(tmp_path, iterations=1, samples=3), ScriptedClient(replies),
                        FakeTrainer(sandbox), sandbox=sandbox)  # fmt: skip
    parallel = run_search(config(tmp_path, iterations=1, samples=3, workers=3),
                          ScriptedClient(replies), FakeTrainer(sandbox), sandbox=sandbox)  # fmt: skip
    assert [c.fitness.value for c in parallel.iterations[0].candidates] == [
        c.fitness.value for c in serial.iterations[0].candidates
    ]
    assert parallel.best.source == serial.best.source == PROGRAM.format(speed=0.6)


def test_a_program_that_fails_in_training_ends_only_that_candidate(tmp_path, sandbox):
    class RaisingTrainer(FakeTrainer):
        def __call__(self, source, budget):
            if "TARGET_SPEED = 0.2" in source:
                raise RuntimeError("the physics exploded")
            return super().__call__(source, budget)

    client = ScriptedClient([reply(0.2), reply(0.4), reply(0.6)])
    result = run_search(
        config(tmp_path, iterations=1), client, RaisingTrainer(sandbox), sandbox=sandbox
    )
    cands = result.iterations[0].candidates
    assert cands[0].error == {
        "stage": "training",
        "kind": "training",
        "message": "training failed: RuntimeError: the physics exploded",
        "seconds": cands[0].error["seconds"],
    }
    assert result.best.source == PROGRAM.format(speed=0.6)


def test_an_iteration_where_everything_failed_leaves_the_conversation(tmp_path, sandbox):
    client = ScriptedClient(["no code"] * 4 + [reply(0.2), reply(0.4)])
    result = run_search(
        config(tmp_path, max_retries=1), client, FakeTrainer(sandbox), sandbox=sandbox
    )
    assert result.iterations[0].best is None
    assert client.requests[4]["messages"] == client.requests[0]["messages"]
    assert result.best.fitness.value == pytest.approx(0.4, abs=0.02)


def test_offline_writer_serves_varied_human_rewards_and_says_so(tmp_path, sandbox):
    writer = OfflineRewardWriter()
    cfg = config(tmp_path, samples=3, iterations=1)

    class TrainOnTarget(FakeTrainer):
        def __call__(self, source, budget):
            return super().__call__(
                source.replace("TARGET_SPEED = 0.6  # m/s forward", "TARGET_SPEED = 0.6"), budget
            )

    result = run_search(cfg, writer, TrainOnTarget(sandbox), sandbox=sandbox)
    cands = result.iterations[0].candidates
    assert all(c.ok for c in cands)
    assert all(c.reply.startswith("Offline reward writer (no LLM)") for c in cands)
    assert cands[0].source.rstrip() == human_reward("go2", "Trot").rstrip()
    assert len({c.source for c in cands}) == 3
    assert result.tokens["total"] == 0
    varied, what = vary_weights(human_reward("go2", "Trot"), 1)
    assert what == "W_SPEED x0.5" and "W_SPEED = 0.5  # offline variation: x0.5" in varied


def test_unknown_skill_is_refused_before_any_call(tmp_path):
    with pytest.raises(ValueError, match="no task fitness function for 'Moonwalk'"):
        config(tmp_path, skill="Moonwalk")


def test_a_spent_token_budget_stops_the_search_cleanly(tmp_path, sandbox):
    client = ScriptedClient([reply(0.2), reply(0.6), reply(0.5)])
    result = run_search(
        config(tmp_path, token_budget=200), client, FakeTrainer(sandbox), sandbox=sandbox
    )
    assert "token budget exhausted" in result.stopped
    assert len(result.iterations) == 1 and result.tokens["total"] == 300
    assert result.best.fitness.value == pytest.approx(0.6, abs=0.02)
    assert json.loads((result.run_dir / "summary.json").read_text())["stopped"] == result.stopped


def test_every_offline_variation_is_a_valid_program():
    from reference_gen.eureka.fitness import FITNESS
    from reference_gen.eureka.reward_program import static_problems

    for robot, skill in FITNESS:
        source = human_reward(robot, skill)
        variants = {vary_weights(source, k)[0] for k in range(6)}
        assert len(variants) == 6, (robot, skill)
        assert all(static_problems(v) == [] for v in variants)


class Overloaded(Exception):
    status_code = 529


class FailingLater(ScriptedClient):
    """Answers its scripted replies, then fails every call with a 529 (after its retries)."""

    def create(self, **kwargs):
        if not self.replies:
            self.requests.append(kwargs)
            raise Overloaded("Overloaded")
        return super().create(**kwargs)


def test_an_llm_failure_in_a_later_iteration_ends_the_search_and_keeps_the_best(tmp_path, sandbox):
    result = run_search(
        config(tmp_path, register=True),
        FailingLater([reply(0.2), reply(0.6)]),
        FakeTrainer(sandbox),
        sandbox=sandbox,
    )
    assert result.stopped.startswith("llm_error: Overloaded 529: Overloaded on the reward_writer")
    assert len(result.iterations) == 1
    assert result.best.fitness.value == pytest.approx(0.6, abs=0.02)
    assert result.registered is not None and result.registered.is_file()
    summary = json.loads((result.run_dir / "summary.json").read_text())
    assert summary["stopped"] == result.stopped and summary["registered"]
    assert (result.run_dir / "best_program.py").is_file()


def test_an_llm_failure_in_a_retry_round_keeps_the_candidates_trained_before_it(tmp_path, sandbox):
    trainer = FakeTrainer(sandbox)
    # slot 0 is trained in round 0; slot 1 has no code, and its retry's call fails for good
    result = run_search(
        config(tmp_path, iterations=1, register=True),
        FailingLater([reply(0.6), "no code here"]),
        trainer,
        sandbox=sandbox,
    )
    assert result.stopped.startswith("llm_error: Overloaded 529: Overloaded on the reward_writer")
    assert len(trainer.trained) == 1 and len(result.iterations) == 1
    first = result.iterations[0]
    assert [(c.index, c.retry, c.ok) for c in first.candidates] == [(0, 0, True), (1, 0, False)]
    assert result.best is first.best is first.candidates[0]
    assert result.best.fitness.value == pytest.approx(0.6, abs=0.02)
    assert result.registered is not None and result.registered.is_file()
    run = result.run_dir
    assert (run / "best_program.py").read_text() == PROGRAM.format(speed=0.6)
    assert json.loads((run / "iter_00" / "summary.json").read_text()) == first.to_dict()
    summary = json.loads((run / "summary.json").read_text())
    assert summary["stopped"] == result.stopped and summary["registered"]
    assert summary["iterations"] == [first.to_dict()]
    assert summary["best"]["fitness"]["value"] == pytest.approx(0.6, abs=0.02)


def test_the_replies_of_the_round_a_call_failed_in_are_still_trained(tmp_path, sandbox):
    class FailsThird(ScriptedClient):
        def create(self, **kwargs):
            if len(self.requests) == 2:  # round 0's third call fails for good
                self.requests.append(kwargs)
                raise Overloaded("Overloaded")
            return super().create(**kwargs)

    trainer = FakeTrainer(sandbox)
    result = run_search(
        config(tmp_path, iterations=2, samples=3),
        FailsThird([reply(0.4), reply(0.6), reply(0.5)]),
        trainer,
        sandbox=sandbox,
    )
    assert result.stopped.startswith("llm_error: Overloaded 529")
    assert len(trainer.trained) == 2 and len(result.iterations) == 1  # the two paid replies
    assert [(c.index, c.ok) for c in result.iterations[0].candidates] == [(0, True), (1, True)]
    assert result.best.fitness.value == pytest.approx(0.6, abs=0.02)


def test_a_token_budget_spent_before_a_retry_round_keeps_the_iteration(tmp_path, sandbox):
    client = ScriptedClient([reply(0.4), "no code here", reply(0.6)])
    result = run_search(
        config(tmp_path, token_budget=300), client, FakeTrainer(sandbox), sandbox=sandbox
    )
    assert "token budget exhausted" in result.stopped
    assert len(client.requests) == 2 and result.tokens["total"] == 300
    assert [it.to_dict()["samples"] for it in result.iterations] == [2]
    assert result.iterations[0].tokens == 300
    assert result.best.fitness.value == pytest.approx(0.4, abs=0.02)
    assert (result.run_dir / "iter_00" / "summary.json").is_file()
    assert not (result.run_dir / "iter_01").exists()


def test_a_refused_first_request_propagates_with_the_transcript_path(tmp_path, sandbox):
    from reference_gen.agents.calls import LLMRequestError

    class Unauthorized(Exception):
        status_code = 401

    class Refusing(ScriptedClient):
        def create(self, **kwargs):
            raise Unauthorized("invalid x-api-key")

    with pytest.raises(LLMRequestError, match="ANTHROPIC_API_KEY") as err:
        run_search(config(tmp_path), Refusing([]), FakeTrainer(sandbox), sandbox=sandbox)
    path = err.value.transcript_path
    assert path.name == "transcript.json" and path.is_file()
