"""``dagger``: distil a tiny sb3-ppo teacher; the student loads, acts, and the BC loss falls."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

from mimic_cli.main import main
from mimic_envs import trainers
from mimic_envs.trainers.base import write_policy_info
from mimic_envs.trainers.dagger import AggregatedDataset, DAggerConfig

ENV_ID = "MimicGo2-Custom-v0"
SMALL = {
    "num_envs": 2,
    "rollout_steps": 128,
    "beta_decay_iterations": 4,
    "bc_epochs": 2,
    "minibatch_size": 128,
    "hidden_sizes": (64, 64),
    "checkpoint_every": 0,
}


@pytest.fixture(scope="module")
def teacher_dir(tmp_path_factory, reference_path):
    """A real (barely trained) sb3-ppo teacher on the sway reference."""
    sb3 = trainers.get_trainer("sb3-ppo")
    config = sb3.make_config(
        ENV_ID,
        {
            "num_envs": 1,
            "vec_env": "serial",
            "num_steps": 256,
            "minibatch_size": 64,
            "hidden_sizes": (64, 64),
            "checkpoint_every": 0,
        },
    )
    out = tmp_path_factory.mktemp("teacher")
    sb3.train(
        ENV_ID,
        config,
        out,
        steps=1024,
        env_kwargs={"reference": str(reference_path)},
        progress=False,
    )
    return out / "policy"


@pytest.fixture(scope="module")
def run(tmp_path_factory, teacher_dir):
    trainer = trainers.get_trainer("dagger")
    config = trainer.make_config(ENV_ID, {**SMALL, "teacher": str(teacher_dir)})
    out = tmp_path_factory.mktemp("dagger_run")
    # no env_kwargs: the reference comes from the teacher's recorded env kwargs
    return trainer.train(ENV_ID, config, out, seed=0, steps=2048, progress=False)


def _scalars(run_dir, tag):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(run_dir / "tb"))
    events.Reload()
    return [e.value for e in events.Scalars(tag)]


def test_run_folder_and_scalars(run):
    out = run.out_dir
    assert run.env_steps == 2048
    assert (out / "config.json").is_file() and (out / "policy" / "policy.json").is_file()
    assert list((out / "tb").glob("events.out.tfevents.*"))
    beta = _scalars(out, "charts/beta")
    assert len(beta) == 8 and beta[0] == 1.0 and beta[-1] == 0.0
    for tag in ("charts/step_reward", "reward/reward_joint_pos", "err/E_JR", "losses/rollout_mse"):
        assert _scalars(out, tag), tag


def test_bc_loss_decreases(run):
    losses = _scalars(run.out_dir, "losses/bc")
    assert len(losses) == 8 and all(np.isfinite(losses))
    assert losses[-1] < losses[0]


def test_student_loads_and_acts_on_student_obs(run, reference_path):
    policy = trainers.load_policy(run.policy_dir)
    assert policy.obs_mode == "student" and policy.env_id == ENV_ID
    info = trainers.read_policy_info(run.policy_dir)
    assert info["trainer"] == "dagger" and info["teacher"]
    env = gym.make(ENV_ID, reference=reference_path, obs_mode="student")
    obs, _ = env.reset(seed=3)
    action = policy.act(obs)
    assert action.shape == (12,) and np.isfinite(action).all() and np.all(np.abs(action) <= 1)
    assert policy.act(np.stack([obs, obs])).shape == (2, 12)
    for _ in range(30):
        obs, reward, terminated, truncated, _ = env.step(policy.act(obs))
        assert np.isfinite(reward)
        if terminated or truncated:
            obs, _ = env.reset()
    env.close()


def test_missing_teacher_is_a_clear_error(tmp_path):
    trainer = trainers.get_trainer("dagger")
    with pytest.raises(ValueError, match="--teacher"):
        trainer.train(ENV_ID, DAggerConfig(), tmp_path / "a", steps=10)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        trainer.train(ENV_ID, DAggerConfig(teacher=str(tmp_path / "nope")), tmp_path / "b")
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(FileNotFoundError, match=r"policy\.json"):
        trainer.train(ENV_ID, DAggerConfig(teacher=str(empty)), tmp_path / "c")


def test_student_teacher_is_refused(tmp_path):
    fake = tmp_path / "student_policy"
    write_policy_info(fake, "dagger", ENV_ID, "student")
    with pytest.raises(ValueError, match="obs_mode='teacher'"):
        trainers.get_trainer("dagger").train(ENV_ID, DAggerConfig(teacher=str(fake)), tmp_path)


def test_cli_teacher_flag_sets_the_config(teacher_dir, tmp_path, capsys):
    out = tmp_path / "cli_run"
    argv = [
        "train",
        ENV_ID,
        "--trainer",
        "dagger",
        "--teacher",
        str(teacher_dir),
        "--steps",
        "256",
        "--out",
        str(out),
        "--no-progress",
        "--set",
        "num_envs=1",
        "--set",
        "rollout_steps=128",
        "--set",
        "hidden_sizes=[32, 32]",
    ]
    assert main(argv) == 0
    assert "policy:" in capsys.readouterr().out
    info = trainers.read_policy_info(out)
    assert info["config"]["teacher"] == str(teacher_dir) and info["obs_mode"] == "student"


def test_aggregated_dataset_moments_follow_evictions():
    rng = np.random.default_rng(0)
    data = AggregatedDataset(capacity=50, obs_dim=3, act_dim=2)
    rows = rng.normal(2.0, 3.0, size=(130, 3)).astype(np.float32)
    for chunk in np.array_split(rows, 7):
        data.add(chunk, np.zeros((len(chunk), 2), np.float32))
    assert data.size == 50
    mean, std = data.mean_std()
    kept = rows[-50:]
    np.testing.assert_allclose(mean, kept.mean(0), rtol=1e-4)
    np.testing.assert_allclose(std, kept.std(0), rtol=1e-3)
    assert sorted(map(tuple, data.obs)) == sorted(map(tuple, kept))


def test_mimic_eval_runs_the_student_on_student_observations(run, capsys):
    import json

    from mimic_cli.main import main
    from mimic_envs.evaluation import TRACKING_KEYS

    code = main(["eval", ENV_ID, "--policy", str(run.policy_dir), "--episodes", "1",
                 "--robustness-episodes", "1", "--json"])  # fmt: skip
    assert code == 0
    figures = json.loads(capsys.readouterr().out)
    assert figures["trainer"] == "dagger"
    for key in (*TRACKING_KEYS, "success_rate", "time_to_failure"):
        assert key in figures, key
    assert all(figures[k] is not None for k in TRACKING_KEYS)
