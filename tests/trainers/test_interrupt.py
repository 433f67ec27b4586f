"""Ctrl-C in a run saves the weights of its last finished update (policy/ and
checkpoints/step_<N>/), records ``"interrupted": true``, and says so in one line."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

import torch

from mimic_cli.main import main
from mimic_envs import trainers
from mimic_envs.trainers.base import policy_folder
from mimic_envs.trainers.run_folder import TrainingInterrupted

ENV_ID = "MimicGo2-Trot-v0"
BATCH = 64  # env steps per update of every config below
CONFIGS = {
    "sb3-ppo": {"num_envs": 4, "num_steps": 16, "minibatch_size": 32, "update_epochs": 1,
                "hidden_sizes": [16], "checkpoint_every": 0},
    "torchrl-ppo": {"num_envs": 4, "num_steps": 16, "minibatch_size": 32, "update_epochs": 1,
                    "hidden_sizes": [16], "checkpoint_every": 0, "obs_norm_steps": 64},
    "dagger": {"num_envs": 4, "rollout_steps": 16, "minibatch_size": 32, "bc_epochs": 1,
               "hidden_sizes": [16], "checkpoint_every": 0, "dataset_size": 1024},
}  # fmt: skip
STEPS_PER_UPDATE = 2  # optimizer steps per update: 64 rows in minibatches of 32, one epoch


@pytest.fixture(scope="module")
def teacher(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("teacher")
    _train("sb3-ppo", out, 64)
    return out


def _train(name: str, out: Path, steps: int, teacher: Path | None = None) -> None:
    trainer = trainers.get_trainer(name)
    overrides = {**CONFIGS[name], **({"teacher": str(teacher)} if teacher else {})}
    trainer.train(ENV_ID, trainer.make_config(ENV_ID, overrides), out, steps=steps,
                  env_kwargs={"randomize": False}, progress=False)  # fmt: skip


def _interrupt_at_optimizer_step(monkeypatch, n: int) -> None:
    """Ctrl-C at the ``n``-th Adam step (1-based), before it applies."""
    calls = [0]
    step = torch.optim.Adam.step

    def interrupting(self, *args, **kwargs):
        calls[0] += 1
        if calls[0] == n:
            raise KeyboardInterrupt
        return step(self, *args, **kwargs)

    monkeypatch.setattr(torch.optim.Adam, "step", interrupting)


def _actions(folder: Path) -> np.ndarray:
    """The policy's actions for a fixed batch of observations."""
    policy = trainers.load_policy(folder)
    env = gym.make(ENV_ID, obs_mode=policy.obs_mode, randomize=False)
    obs_dim = env.observation_space.shape[0]
    env.close()
    return policy.act(np.random.default_rng(0).normal(size=(8, obs_dim)).astype(np.float32))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["sb3-ppo", "torchrl-ppo", "dagger"])
def test_ctrl_c_mid_update_saves_the_last_finished_one(tmp_path, monkeypatch, teacher, name):
    teacher_dir = teacher if name == "dagger" else None
    _train(name, tmp_path / "one", BATCH, teacher_dir)  # one update, uninterrupted
    # Ctrl-C halfway through the second update: its first minibatch has changed the weights
    _interrupt_at_optimizer_step(monkeypatch, STEPS_PER_UPDATE + 2)
    out = tmp_path / "cut"
    with pytest.raises(TrainingInterrupted) as info:
        _train(name, out, 400_000, teacher_dir)
    assert info.value.env_steps == BATCH and info.value.policy_dir == out / "policy"
    assert str(info.value) == (
        f"interrupted after {BATCH} env steps trained; policy saved to {out / 'policy'}"
    )
    record = json.loads((out / "config.json").read_text())
    assert record["interrupted"] is True and record["trained_steps"] == BATCH
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == [f"step_{BATCH}"]
    info_json = json.loads((out / "policy" / "policy.json").read_text())
    assert info_json["env_steps"] == BATCH
    # the weights of the first update, not the half-done second one
    np.testing.assert_allclose(_actions(out), _actions(tmp_path / "one"), atol=1e-6)
    np.testing.assert_allclose(_actions(out / "checkpoints" / f"step_{BATCH}"), _actions(out))
    if name == "sb3-ppo":  # model.zip as a whole is the first update's: count and Adam state
        from stable_baselines3 import PPO

        saved, one = (
            PPO.load(out / "policy" / "model.zip"),
            PPO.load(tmp_path / "one" / "policy" / "model.zip"),
        )
        assert saved.num_timesteps == BATCH
        adam = [m.policy.optimizer.state_dict()["state"][0]["step"] for m in (saved, one)]
        assert float(adam[0]) == float(adam[1]) == STEPS_PER_UPDATE


def test_ctrl_c_before_the_first_update_saves_nothing(tmp_path, monkeypatch, capsys):
    _interrupt_at_optimizer_step(monkeypatch, 1)
    out = tmp_path / "run"
    sets = [a for k, v in CONFIGS["sb3-ppo"].items() for a in ("--set", f"{k}={json.dumps(v)}")]
    argv = ["train", ENV_ID, "--out", str(out), "--steps", "400000", "--no-progress",
            "--no-randomize", *sets]  # fmt: skip
    assert main(argv) == 130
    err = capsys.readouterr().err.strip()
    assert err == (
        f"interrupted before the first update finished: nothing was trained or saved in {out}"
    )
    assert list(out.iterdir()) == []  # no run left behind: a retry is not refused
    with pytest.raises(FileNotFoundError, match=r"no policy\.json"):
        policy_folder(out)


def test_an_unfinished_run_names_its_latest_checkpoint(tmp_path):
    (tmp_path / "config.json").write_text("{}")
    with pytest.raises(FileNotFoundError) as info:
        policy_folder(tmp_path)
    assert str(info.value) == (
        f"{tmp_path} is an unfinished run (no policy/ yet); it has no checkpoint yet"
    )
    for n in (900, 12000, 3000):
        (tmp_path / "checkpoints" / f"step_{n}").mkdir(parents=True)
        (tmp_path / "checkpoints" / f"step_{n}" / "policy.json").write_text("{}")
    (tmp_path / "checkpoints" / "step_99999").mkdir()  # no policy.json: not a checkpoint
    with pytest.raises(FileNotFoundError) as info:
        policy_folder(tmp_path)
    assert str(info.value) == (
        f"{tmp_path} is an unfinished run (no policy/ yet); its latest checkpoint: "
        f"{tmp_path / 'checkpoints' / 'step_12000'}"
    )


@pytest.mark.slow
def test_sigint_to_mimic_train(tmp_path):
    """A real SIGINT to a `mimic train` process: exit 130, one line, a loadable policy/."""
    out = tmp_path / "run"
    sets = [a for k, v in CONFIGS["sb3-ppo"].items() for a in ("--set", f"{k}={json.dumps(v)}")]
    # the child takes SIGINT as Python's KeyboardInterrupt even where this process ignores it
    code = ("import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
            "from mimic_cli.main import main; sys.exit(main(sys.argv[1:]))")  # fmt: skip
    argv = [sys.executable, "-c", code, "train", ENV_ID, "--out", str(out), "--steps", "400000",
            "--no-progress", "--no-randomize", *sets]  # fmt: skip
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "MUJOCO_GL": "egl"})  # fmt: skip
    deadline = time.monotonic() + 60
    while not (out / "tb" / "progress.csv").is_file() and time.monotonic() < deadline:
        time.sleep(0.2)  # the first update has been logged
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    record = json.loads((out / "config.json").read_text())
    n = record["trained_steps"]
    assert record["interrupted"] is True and n > 0 and n % BATCH == 0
    assert err.strip().splitlines()[-1] == (
        f"interrupted after {n} env steps trained; policy saved to {out / 'policy'}"
    )
    assert (out / "checkpoints" / f"step_{n}" / "policy.json").is_file()
    assert trainers.load_policy(out).obs_mode == "teacher"
