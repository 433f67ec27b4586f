"""An observation mode given as an env argument: refused when it contradicts the trainer's,
kept when it agrees, and what ``policy.json`` records is what the env was made with; the PPO
trainers refuse ``obs_mode="dict"`` before any env is made."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

from mimic_envs import trainers
from mimic_envs.envs.config import MimicEnvConfig, ObservationConfig
from mimic_envs.trainers.obs_modes import (
    check_policy_obs_mode,
    ppo_env_kwargs,
    requested_obs_modes,
)

ENV_ID = "MimicGo2-Custom-v0"
PPO = ("sb3-ppo", "torchrl-ppo")
TINY = {
    "num_envs": 2,
    "num_steps": 32,
    "minibatch_size": 64,
    "update_epochs": 1,
    "hidden_sizes": (32, 32),
    "checkpoint_every": 0,
}
STEPS = 64


def ppo_run(name: str, out: Path, reference: Path, config: dict, env_kwargs: dict) -> dict:
    """Train ``name`` for :data:`STEPS` steps into ``out``; its ``policy.json``."""
    trainer = trainers.get_trainer(name)
    cfg = trainer.make_config(ENV_ID, {**TINY, **config})
    trainer.train(ENV_ID, cfg, out, steps=STEPS, progress=False,
                  env_kwargs={"reference": str(reference), **env_kwargs})  # fmt: skip
    return json.loads((out / "policy" / "policy.json").read_text())


def test_requested_modes_of_every_spelling():
    kwargs = {
        "obs_mode": "student",
        "observation__mode": "dict",
        "observation": {"mode": "teacher"},
        "config": MimicEnvConfig(observation=ObservationConfig(mode="student")),
    }
    assert requested_obs_modes(kwargs) == [
        ("obs_mode", "student"),
        ("observation__mode", "dict"),
        ("observation", "teacher"),
        ("config", "student"),
    ]
    assert requested_obs_modes({"config": {"observation": {"mode": "dict"}}}) == [
        ("config", "dict")
    ]
    assert requested_obs_modes({"obs_mode": None, "reward__joint_pos_weight": 0.5}) == []


def test_ppo_env_kwargs_agreeing_and_contradicting():
    cfg = trainers.get_trainer("sb3-ppo").make_config(ENV_ID, {"obs_mode": "student"})
    merged = ppo_env_kwargs(cfg, {"obs_mode": "student", "randomize": True})
    assert merged == {"obs_mode": "student", "randomize": True}
    with pytest.raises(ValueError) as err:
        ppo_env_kwargs(cfg, {"observation__mode": "teacher"})
    message = str(err.value)
    assert "\n" not in message
    assert "observation__mode='teacher'" in message and "obs_mode 'student'" in message
    assert "--set obs_mode=teacher" in message
    # the config's own env_kwargs are env arguments too
    cfg = trainers.get_trainer("sb3-ppo").make_config(ENV_ID, {"env_kwargs": {"obs_mode": "dict"}})
    with pytest.raises(ValueError, match=r"obs_mode='dict'.*obs_mode 'teacher'"):
        ppo_env_kwargs(cfg, None)


@pytest.mark.parametrize("name", PPO)
def test_contradicting_env_arg_refused_before_the_run(name, tmp_path, reference_path):
    out = tmp_path / "run"
    with pytest.raises(ValueError) as err:
        ppo_run(name, out, reference_path, {}, {"obs_mode": "student"})
    message = str(err.value)
    assert "\n" not in message
    assert "obs_mode='student'" in message and "obs_mode 'teacher'" in message
    assert "--set obs_mode=student" in message
    assert not out.exists()  # refused before the run folder changed


@pytest.mark.parametrize("name", PPO)
def test_dict_obs_mode_refused_before_any_env(name, tmp_path, reference_path, monkeypatch):
    def no_env(*args, **kwargs):
        raise AssertionError("an env was made")

    monkeypatch.setattr(gym, "make", no_env)
    monkeypatch.setattr(gym, "make_vec", no_env)
    out = tmp_path / "run"
    with pytest.raises(ValueError) as err:
        ppo_run(name, out, reference_path, {"obs_mode": "dict"}, {})
    message = str(err.value)
    assert "\n" not in message
    assert message.startswith(f"obs_mode must be 'teacher' or 'student' for {name}, got 'dict'")
    assert "mimic distill" in message
    assert not out.exists()
    with pytest.raises(ValueError, match=r"got 'studnet'$"):
        check_policy_obs_mode(name, "studnet")


@pytest.mark.parametrize("name", PPO)
def test_agreeing_env_arg_records_the_env_mode(name, tmp_path, reference_path):
    info = ppo_run(name, tmp_path / "run", reference_path, {"obs_mode": "student"},
                   {"obs_mode": "student"})  # fmt: skip
    assert info["obs_mode"] == info["env_kwargs"]["obs_mode"] == "student"
    run = json.loads((tmp_path / "run" / "config.json").read_text())
    assert run["env_kwargs"]["obs_mode"] == "student"
    policy = trainers.load_policy(tmp_path / "run" / "policy")
    env = gym.make(f"mimic_envs:{ENV_ID}", **info["env_kwargs"])  # the env it was trained on
    try:
        obs, _ = env.reset(seed=0)
        action = policy.act(obs)
    finally:
        env.close()
    assert action.shape == env.action_space.shape and np.all(np.isfinite(action))


@pytest.fixture(scope="module")
def teacher(tmp_path_factory, reference_path) -> Path:
    """A tiny sb3-ppo teacher trained with an agreeing ``obs_mode="teacher"`` env argument."""
    out = tmp_path_factory.mktemp("teacher")
    info = ppo_run("sb3-ppo", out, reference_path, {}, {"obs_mode": "teacher"})
    assert info["obs_mode"] == info["env_kwargs"]["obs_mode"] == "teacher"
    return out / "policy"


def dagger_config(teacher: Path):
    return trainers.get_trainer("dagger").make_config(ENV_ID, {
        "teacher": str(teacher), "num_envs": 2, "rollout_steps": 32, "bc_epochs": 1,
        "minibatch_size": 32, "hidden_sizes": (32, 32), "checkpoint_every": 0,
    })  # fmt: skip


@pytest.mark.parametrize("mode", ["teacher", "studnet"])
def test_dagger_refuses_another_mode(mode, teacher, tmp_path, reference_path):
    out = tmp_path / "student"
    with pytest.raises(ValueError) as err:
        trainers.get_trainer("dagger").train(
            ENV_ID, dagger_config(teacher), out, steps=STEPS, progress=False,
            env_kwargs={"reference": str(reference_path), "obs_mode": mode},
        )  # fmt: skip
    message = str(err.value)
    assert "\n" not in message and f"obs_mode={mode!r}" in message and "dagger" in message
    assert not out.exists()


def test_dagger_agreeing_mode_records_student(teacher, tmp_path, reference_path):
    out = tmp_path / "student"
    trainers.get_trainer("dagger").train(
        ENV_ID, dagger_config(teacher), out, steps=STEPS, progress=False,
        env_kwargs={"reference": str(reference_path), "obs_mode": "student"},
    )  # fmt: skip
    info = json.loads((out / "policy" / "policy.json").read_text())
    assert info["obs_mode"] == info["env_kwargs"]["obs_mode"] == "student"
    env = gym.make(f"mimic_envs:{ENV_ID}", **info["env_kwargs"])
    try:
        action = trainers.load_policy(out / "policy").act(env.reset(seed=0)[0])
    finally:
        env.close()
    assert action.shape == env.action_space.shape


def test_cli_env_arg_obs_mode_refused_in_one_line(tmp_path, reference_path):
    out = tmp_path / "run"
    argv = [sys.executable, "-m", "mimic_cli.main", "train", ENV_ID, "--steps", "64",
            "--set", "num_envs=2", "--set", "num_steps=32", "--env-arg",
            f"reference={json.dumps(str(reference_path))}", "--env-arg", "obs_mode=student",
            "--out", str(out), "--no-progress"]  # fmt: skip
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=300,
                          env={**os.environ, "MUJOCO_GL": "egl"})  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: env argument obs_mode='student'")
    assert "--set obs_mode=student" in lines[0]
    assert not out.exists()


def test_a_whole_env_config_with_the_default_mode_asks_for_no_mode():
    """A full ``config=`` carries the default observation mode without asking for it (a student
    run passing a tuned MimicEnvConfig was refused)."""
    from mimic_envs.envs.config import MimicEnvConfig, make_config
    from mimic_envs.trainers.obs_modes import requested_obs_modes

    tuned = make_config(MimicEnvConfig(), termination__episode_length_s=5.0)
    assert requested_obs_modes({"config": tuned}) == []
    assert requested_obs_modes({"config": {"observation": {"mode": "teacher"}}}) == []
    student = make_config(MimicEnvConfig(), observation__mode="student")
    assert requested_obs_modes({"config": student}) == [("config", "student")]
