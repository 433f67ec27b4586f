"""``torchrl-ppo``: a short run writes the run folder, and its policy loads and acts."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("torchrl")

from mimic_envs import trainers
from mimic_envs.trainers.torchrl_env import METRIC_NAMES
from mimic_envs.trainers.torchrl_ppo import TorchRLPPOConfig

ENV_ID = "MimicGo2-Custom-v0"

SMALL = {
    "num_envs": 2,
    "vec_env": "subproc",
    "num_workers": 2,  # exercises the ParallelEnv path
    "num_steps": 512,
    "minibatch_size": 256,
    "update_epochs": 2,
    "hidden_sizes": (64, 64),
    "obs_norm_steps": 200,
    "checkpoint_every": 1024,
}


@pytest.fixture(scope="module")
def run(tmp_path_factory, reference_path):
    trainer = trainers.get_trainer("torchrl-ppo")
    config = trainer.make_config(ENV_ID, SMALL)
    out = tmp_path_factory.mktemp("torchrl_run")
    result = trainer.train(
        ENV_ID,
        config,
        out,
        seed=1,
        steps=3072,
        env_kwargs={"reference": str(reference_path)},
        progress=False,
    )
    return result


@pytest.mark.slow
def test_run_folder(run):
    out = run.out_dir
    assert run.env_steps == 3072 and run.steps_per_second > 0
    assert (out / "config.json").is_file()
    assert list((out / "tb").glob("events.out.tfevents.*"))
    assert (out / "policy" / "policy.json").is_file()
    assert sorted(p.name for p in (out / "checkpoints").iterdir())[0].startswith("step_")
    assert "charts/step_reward" in run.metrics and "err/E_JR" in run.metrics
    info = trainers.read_policy_info(out / "policy")
    assert info["trainer"] == "torchrl-ppo" and info["obs_mode"] == "teacher"


@pytest.mark.slow
def test_tensorboard_has_the_sb3_scalars(run):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(run.out_dir / "tb"))
    events.Reload()
    tags = set(events.Tags()["scalars"])
    assert {"charts/step_reward", "losses/policy_loss", "losses/value_loss", "perf/steps_per_sec",
            "train/learning_rate"} <= tags  # fmt: skip
    assert {name for name in METRIC_NAMES} <= tags  # reward/<term> and err/<E_*>


@pytest.mark.slow
def test_policy_loads_and_acts(run, reference_path):
    policy = trainers.load_policy(run.out_dir)  # the run folder works too
    assert policy.env_id == ENV_ID and policy.obs_mode == "teacher"
    env = gym.make(ENV_ID, reference=reference_path, obs_mode="teacher")
    obs, _ = env.reset(seed=0)
    action = policy.act(obs)
    assert action.shape == (12,) and np.isfinite(action).all()
    assert np.all(np.abs(action) <= 1.0)
    assert policy.act(np.stack([obs] * 3)).shape == (3, 12)
    np.testing.assert_allclose(policy.act(np.stack([obs] * 3))[1], action, rtol=1e-5, atol=1e-6)
    for _ in range(60):
        obs, reward, terminated, truncated, _ = env.step(policy.act(obs))
        assert np.isfinite(reward)
        if terminated or truncated:
            obs, _ = env.reset()
    env.close()


def test_bad_worker_split_is_a_clear_error(tmp_path):
    trainer = trainers.get_trainer("torchrl-ppo")
    with pytest.raises(ValueError, match="multiple of num_workers"):
        trainer.train(
            ENV_ID,
            TorchRLPPOConfig(num_envs=3, num_workers=2, vec_env="subproc"),
            tmp_path,
            steps=10,
        )


def test_config_fields_are_documented():
    import dataclasses

    from field_docs import undocumented_fields

    assert trainers.get_trainer("torchrl-ppo").config_class is TorchRLPPOConfig
    names = {f.name for f in dataclasses.fields(TorchRLPPOConfig)}
    assert {"total_steps", "num_envs", "num_steps", "hidden_sizes", "obs_mode"} <= names
    assert undocumented_fields(TorchRLPPOConfig) == []


@pytest.mark.slow
def test_mimic_eval_reports_every_metric(run, capsys):
    import json

    from mimic_cli.main import main
    from mimic_envs.evaluation import TRACKING_KEYS

    code = main(["eval", ENV_ID, "--policy", str(run.policy_dir), "--episodes", "1",
                 "--robustness-episodes", "1", "--json"])  # fmt: skip
    assert code == 0
    figures = json.loads(capsys.readouterr().out)
    assert figures["trainer"] == "torchrl-ppo"
    for key in (*TRACKING_KEYS, "mean_velocity", "periodic_stability", "stance_duty",
                "success_rate", "time_to_failure", "distance_travelled"):  # fmt: skip
        assert key in figures, key
    assert all(figures[k] is not None and figures[k] >= 0 for k in TRACKING_KEYS)
