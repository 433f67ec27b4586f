"""``torchrl-ppo`` trains a Eureka env (a reward program's components as its reward terms) on
every ``vec_env`` path, logging the components the env reports, as ``sb3-ppo`` does."""

from __future__ import annotations

import gymnasium as gym
import pytest

pytest.importorskip("torch")
pytest.importorskip("torchrl")

from mimic_envs import trainers
from mimic_envs.trainers.torchrl_env import (
    METRIC_NAMES,
    env_term_names,
    metric_names,
    reward_term_names,
)

ENV_ID = "EurekaGo2-Trot-v0"
TINY = {"num_envs": 2, "num_steps": 64, "minibatch_size": 64, "update_epochs": 1,
        "hidden_sizes": (32, 32), "obs_norm_steps": 64}  # fmt: skip


def components() -> tuple[str, ...]:
    env = gym.make(f"mimic_envs:{ENV_ID}")
    try:
        return tuple(env.unwrapped.reward_components)
    finally:
        env.close()


def test_the_metric_names_are_the_terms_the_env_reports():
    names = components()
    assert env_term_names(ENV_ID, {}) == names and "reward_joint_pos" not in names
    assert env_term_names("MimicGo2-Trot-v0", {}) == tuple(
        n.removeprefix("reward/") for n in METRIC_NAMES if n.startswith("reward/")
    )
    venv = gym.make_vec(f"mimic_envs:{ENV_ID}", num_envs=2, vectorization_mode="vector_entry_point")
    try:
        assert reward_term_names(venv) == names
    finally:
        venv.close()
    assert metric_names(names)[: len(names)] == tuple(f"reward/{n}" for n in names)


@pytest.mark.slow
@pytest.mark.parametrize(
    "vec_env", ["batched", "serial", pytest.param("subproc", id="subproc_2_workers")]
)
def test_torchrl_ppo_trains_a_eureka_env(tmp_path, vec_env):
    trainer = trainers.get_trainer("torchrl-ppo")
    extra = {"num_workers": 2} if vec_env == "subproc" else {}
    config = trainer.make_config(ENV_ID, {**TINY, "vec_env": vec_env, **extra})
    result = trainer.train(ENV_ID, config, tmp_path / "run", steps=128, progress=False)
    assert result.env_steps == 128
    assert {f"reward/{n}" for n in components()} <= set(result.metrics)
    assert "err/E_RP" in result.metrics and "charts/imitation_reward" not in result.metrics
    assert not any(k.startswith("reward/reward_") for k in result.metrics)
    policy = trainers.load_policy(tmp_path / "run")
    assert policy.env_id == ENV_ID
