"""A tiny ``trainer.train()`` from Python leaves the caller's random streams as they were and
no file of the run open."""

from __future__ import annotations

import os
import random
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

from mimic_envs.envs.synthetic import trot_reference  # noqa: E402
from mimic_envs.references import write_npz_atomic  # noqa: E402
from mimic_envs.trainers import get_trainer  # noqa: E402
from mimic_envs.trainers.torch_policy import keep_torch_settings  # noqa: E402

TINY = {"num_envs": 2, "vec_env": "serial", "num_steps": 16, "minibatch_size": 32,
        "update_epochs": 1, "hidden_sizes": [8]}  # fmt: skip


def draws() -> tuple[float, float, float]:
    return random.random(), float(np.random.random()), float(torch.rand(1))


def seed_caller() -> None:
    random.seed(123)
    np.random.seed(123)
    torch.manual_seed(123)


def test_keep_torch_settings_restores_the_global_generators():
    seed_caller()
    expected = draws()
    seed_caller()
    with keep_torch_settings():
        random.seed(0)
        np.random.seed(0)
        torch.manual_seed(0)
        draws()
    assert draws() == expected


def open_paths() -> set[str]:
    fds = Path("/proc/self/fd")
    return {os.path.realpath(p) for p in fds.iterdir()} if fds.is_dir() else set()


def test_sb3_train_restores_the_callers_random_streams_and_closes_its_files(tmp_path):
    reference = write_npz_atomic(trot_reference("go2"), tmp_path / "trot.npz")
    trainer = get_trainer("sb3-ppo")
    cfg = trainer.make_config("MimicGo2-Custom-v0", TINY)
    seed_caller()
    expected = draws()
    seed_caller()
    out = tmp_path / "run"
    trainer.train("MimicGo2-Custom-v0", cfg, out, seed=7, steps=32,
                  env_kwargs={"reference": str(reference)}, progress=False)  # fmt: skip
    assert draws() == expected
    progress = os.path.realpath(out / "tb" / "progress.csv")
    assert Path(progress).is_file()
    if Path("/proc/self/fd").is_dir():
        assert progress not in open_paths()
