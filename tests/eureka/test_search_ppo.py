"""The search with the real PPO trainer (sb3-ppo, a few hundred steps) on the real
``EurekaGo2-Trot-v0`` and a scripted reward writer: the better candidate by F is kept and
registered, the reflection holds every component's statistics, tokens are summed, and a
program that raises at step 10 of training fails alone."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from test_search import PROGRAM, ScriptedClient, reply

from reference_gen.eureka import registered
from reference_gen.eureka.ppo_trainer import PPOCandidateTrainer
from reference_gen.eureka.search import SearchConfig, run_search
from reference_gen.eureka.training import TrainingBudget

pytestmark = [pytest.mark.slow, pytest.mark.timeout(900)]  # PPO in child processes

# valid on the sample step view (its times are 0.08, 1.18, 1.64, 1.88 s); raises when the
# episode clock reaches 0.2 s, at step 10
RAISES_AT_STEP_10 = """\
import numpy as np


def compute_reward(s):
    if np.any((s.time > 0.19) & (s.time < 0.3)):
        raise ValueError("boom at 0.2 s")
    speed = np.exp(-(s.base_lin_vel_b[:, 0] - 0.6) ** 2 / 0.25)
    return speed, {"speed": speed}
"""


def test_one_iteration_with_ppo_on_the_eureka_env(tmp_path, sandbox):
    bad = f"A reward that breaks.\n\n```python\n{RAISES_AT_STEP_10}```\n"
    # iteration 1: three programs, trained two at a time; iteration 2: replies without code,
    # so that the test sees the reflection request without training again
    client = ScriptedClient([reply(0.2), reply(0.6), bad] + ["no code"] * 3)
    config = SearchConfig(
        robot="go2",
        skill="Trot",
        samples=3,
        iterations=2,
        max_retries=0,
        budget=TrainingBudget(env_steps=256, checkpoints=2),
        workers=2,
        out_dir=tmp_path / "runs",
        model="scripted",
        register=True,
    )
    trainer = PPOCandidateTrainer(
        "go2", "Trot", num_envs=4, workers=2, rollout_robots=2, work_dir=tmp_path / "train"
    )
    result = run_search(config, client, trainer, sandbox=sandbox)

    first = result.iterations[0]
    slow, fast, broken = first.candidates
    assert slow.ok and fast.ok and not broken.ok
    values = [slow.fitness.value, fast.fitness.value]
    assert first.best is (slow, fast)[values.index(max(values))] and result.best is first.best
    for cand in (slow, fast):
        t = cand.training
        assert len(t.checkpoints) == 2 and t.checkpoints[-1] >= 256
        assert set(t.components) == {"speed", "upright"}
        assert t.final_rollout.num_robots == 2 and t.final_rollout.label == "policy"
        assert t.info["trainer"] == "sb3-ppo" and t.info["num_envs"] == 4
        assert Path(t.info["run_dir"], "policy", "policy.json").is_file()

    # the program that raises mid-training fails alone, with a structured error
    assert broken.error["stage"] == "training" and broken.error["kind"] == "runtime"
    assert broken.error["step"] == 10 and "boom at 0.2 s" in broken.error["message"]
    saved = json.loads((result.run_dir / "iter_00" / "cand_02" / "result.json").read_text())
    assert saved["ok"] is False and saved["error"]["step"] == 10

    # the reflection in the next request holds every component's statistics
    reflection = client.requests[3]["messages"][2]["content"]
    stats = first.best.training.component_stats()
    for name in ("speed", "upright", "episode_return"):
        line = next(x for x in reflection.splitlines() if x.startswith(f"{name}: ["))
        assert all(word in line for word in ("max", "mean", "min", "trend"))
    assert f"max {stats['speed'].max:.4g}, mean {stats['speed'].mean:.4g}" in reflection
    assert f"task fitness: {first.best.fitness.value:.4g}" in reflection

    assert result.tokens == {"input": 600, "output": 300, "total": 900, "calls": 6}
    assert [it.tokens for it in result.iterations] == [450, 450]

    # the best program is registered: the env uses it from then on
    assert result.registered == registered.registered_reward("go2", "Trot")
    assert result.registered.read_text() == result.best.source
    assert result.best.source in (PROGRAM.format(speed=0.2), PROGRAM.format(speed=0.6))
