"""The search with the real PPO trainer (sb3-ppo, a few hundred steps) and a scripted writer.

The env is ``fake_eureka_env`` (point robots, no physics: the trainer's contract with the
``Eureka…`` envs without their cost); the training, the checkpoint records, the child
processes and the rollout are the real ones. One test trains on the real Eureka env when it
is registered.
"""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import pytest
from fake_eureka_env import FAKE_ID
from test_search import PROGRAM, ScriptedClient, reply

from reference_gen.eureka import registered
from reference_gen.eureka.ppo_trainer import PPOCandidateTrainer, eureka_env_id
from reference_gen.eureka.search import SearchConfig, run_search
from reference_gen.eureka.training import TrainingBudget

pytestmark = pytest.mark.slow

FAKE = f"fake_eureka_env:{FAKE_ID}"

# valid on the sample step view (its times are 0.08, 1.18, 1.64, 1.88 s), raises at step 10
RAISES_AT_STEP_10 = """\
import numpy as np


def compute_reward(s):
    if np.any((s.time > 0.19) & (s.time < 0.3)):
        raise ValueError("boom at 0.2 s")
    speed = np.exp(-(s.base_lin_vel_b[:, 0] - 0.6) ** 2 / 0.25)
    return speed, {"speed": speed}
"""


def trainer(**kw) -> PPOCandidateTrainer:
    return PPOCandidateTrainer(
        "go2", "Trot", n_envs=4, rollout_robots=2, env_id=FAKE, **({"workers": 2} | kw)
    )


def config(tmp_path, **kw) -> SearchConfig:
    base = dict(
        robot="go2",
        skill="Trot",
        samples=2,
        iterations=2,
        max_retries=0,
        budget=TrainingBudget(env_steps=400, checkpoints=3),
        workers=2,
        out_dir=tmp_path / "runs",
        model="scripted",
    )
    return SearchConfig(**(base | kw))


def test_one_iteration_with_ppo_keeps_the_better_candidate(tmp_path, sandbox):
    # iteration 1: two programs, trained in parallel; iteration 2: two replies without code,
    # so that the test sees the reflection request without training again
    client = ScriptedClient([reply(0.2), reply(0.6), "no code", "no code either"])
    result = run_search(
        config(tmp_path, register=True), client, trainer(work_dir=tmp_path / "train"),
        sandbox=sandbox,
    )  # fmt: skip

    first = result.iterations[0]
    assert [c.ok for c in first.candidates] == [True, True]
    values = [c.fitness.value for c in first.candidates]
    assert first.best is first.candidates[values.index(max(values))]
    assert result.best is first.best
    for cand in first.candidates:
        t = cand.training
        assert t.checkpoints[-1] >= 400 and len(t.checkpoints) == 3
        assert set(t.components) == {"speed", "upright"}
        assert t.final_rollout.num_robots == 2 and t.final_rollout.label == "policy"
        assert t.info["trainer"] == "sb3-ppo" and t.info["n_envs"] == 4
        assert Path(t.info["run_dir"], "policy", "policy.json").is_file()

    # the reflection in the next request holds every component's statistics
    reflection = client.requests[2]["messages"][2]["content"]
    stats = first.best.training.component_stats()
    for name in ("speed", "upright", "episode_return"):
        line = next(x for x in reflection.splitlines() if x.startswith(f"{name}: ["))
        assert all(word in line for word in ("max", "mean", "min", "trend"))
    assert f"max {stats['speed'].max:.4g}, mean {stats['speed'].mean:.4g}" in reflection
    assert f"task fitness: {first.best.fitness.value:.4g}" in reflection

    assert result.tokens == {"input": 400, "output": 200, "total": 600, "calls": 4}
    assert [it.tokens for it in result.iterations] == [300, 300]

    # the best program is registered
    assert result.registered is not None and result.register_note is None
    assert registered.registered_reward("go2", "Trot") == result.registered
    assert Path(result.registered).read_text() == result.best.source
    summary = json.loads((result.run_dir / "summary.json").read_text())
    assert summary["registered"] == str(result.registered)

    # a search without a trained candidate registers nothing
    again = run_search(
        config(tmp_path, register=True, iterations=1),
        ScriptedClient(["no code", "no code"]),
        trainer(),
        sandbox=sandbox,
    )
    assert again.registered is None and "nothing to register" in again.register_note


def test_a_program_that_raises_mid_training_fails_alone(tmp_path, sandbox):
    bad = f"A reward that breaks.\n\n```python\n{RAISES_AT_STEP_10}```\n"
    client = ScriptedClient([bad, reply(0.6)])
    result = run_search(config(tmp_path, iterations=1), client, trainer(), sandbox=sandbox)
    broken, good = result.iterations[0].candidates
    assert not broken.ok and good.ok
    assert broken.error["stage"] == "training" and broken.error["kind"] == "runtime"
    assert "boom at 0.2 s" in broken.error["message"]
    assert result.best is good and result.best.source == PROGRAM.format(speed=0.6)
    saved = json.loads((result.run_dir / "iter_00" / "cand_00" / "result.json").read_text())
    assert saved["ok"] is False and saved["error"]["kind"] == "runtime"


def test_the_real_eureka_env_trains_and_rolls_out():
    env_id = eureka_env_id("go2", "Trot")
    if env_id not in gym.registry:
        import mimic_envs  # noqa: F401  (registers the ids)
    if env_id not in gym.registry:
        pytest.skip(f"{env_id} is not registered in this tree")
    from reference_gen.eureka.fitness import evaluate_fitness
    from reference_gen.eureka.human_rewards import human_reward

    t = PPOCandidateTrainer("go2", "Trot", n_envs=4, rollout_robots=2, in_process=True)
    training = t(human_reward("go2", "Trot"), TrainingBudget(env_steps=256, checkpoints=2))
    assert len(training.checkpoints) == 2 and training.components
    assert training.final_rollout.num_robots == 2
    evaluate_fitness(training.final_rollout, "Trot")  # scores without error
