"""The best program of a search is registered: ``gym.make("Eureka…")`` uses it from then on."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from test_search import PROGRAM, ScriptedClient, reply

from mimic_envs import robots
from reference_gen.eureka import registered
from reference_gen.eureka.replay import standing_still
from reference_gen.eureka.search import SearchConfig, run_search
from reference_gen.eureka.training import CandidateTraining, TrainingBudget


def stand_trainer(source: str, budget: TrainingBudget) -> CandidateTraining:
    """No training: the Go2-W standing still, the same for every program."""
    steps = budget.checkpoint_steps()
    return CandidateTraining(
        checkpoints=tuple(steps),
        episode_return=tuple(float(i) for i in range(len(steps))),
        components={"speed": tuple(0.1 * i for i in range(len(steps)))},
        final_rollout=standing_still(robots.load("go2w"), 50, skill="FrontFlip"),
        env_steps=budget.env_steps,
    )


def search(tmp_path, sandbox, speed: float, **kw):
    config = SearchConfig(
        robot="go2w",
        skill="FrontFlip",
        samples=1,
        iterations=1,
        budget=TrainingBudget(env_steps=100, checkpoints=2),
        out_dir=tmp_path / "runs",
        model="scripted",
        register=True,
        **kw,
    )
    return run_search(config, ScriptedClient([reply(speed)]), stand_trainer, sandbox=sandbox)


def test_the_best_program_is_what_the_env_uses_from_then_on(tmp_path, sandbox):
    env_id = "EurekaGo2W-FrontFlip-v0"
    before = gym.make(env_id)
    assert before.unwrapped.reward_origin == "hand-written"
    before.close()

    result = search(tmp_path, sandbox, 0.7)
    assert result.registered == registered.registered_reward("go2w", "FrontFlip")
    assert result.registered.read_text() == PROGRAM.format(speed=0.7)
    meta = registered.registered_meta("go2w", "FrontFlip")
    assert meta["run_dir"] == str(result.run_dir) and "fitness" in meta

    env = gym.make(env_id)
    try:
        assert env.unwrapped.reward_origin.startswith("registered")
        assert env.unwrapped.reward_source == PROGRAM.format(speed=0.7)
        env.reset(seed=0)
        *_, info = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
        assert set(info["reward_terms"]) == {"speed", "upright"}
    finally:
        env.close()


def test_an_earlier_registration_is_kept_unless_replace(tmp_path, sandbox):
    first = search(tmp_path, sandbox, 0.7)
    second = search(tmp_path, sandbox, 0.4)
    assert second.registered is None and "pass --replace" in second.register_note
    assert registered.registered_reward("go2w", "FrontFlip").read_text() == first.best.source
    third = search(tmp_path, sandbox, 0.4, replace=True)
    assert third.registered.read_text() == PROGRAM.format(speed=0.4)
    backups = sorted(p.name for p in third.registered.parent.glob("reward.*.py"))
    assert backups == ["reward.1.py"]
