"""`mimic train` checks the effective configuration (--config, --set) before the run folder
changes, and takes a run's config.json in --config to rerun that run."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

import torch

from mimic_cli.main import main

ENV_ID = "MimicGo2-Trot-v0"
SETS = ("num_envs=4", "num_steps=16", "minibatch_size=32", "update_epochs=1",
        "hidden_sizes=[16]", "checkpoint_every=0")  # fmt: skip
TINY = ["--steps", "64", "--no-progress", *(a for s in SETS for a in ("--set", s))]
NO_CUDA = pytest.mark.skipif(torch.cuda.is_available(), reason="needs a machine without CUDA")


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert err.splitlines() == [err] and err.startswith("error: ")
    return err


@pytest.fixture(scope="module")
def earlier(tmp_path_factory) -> Path:
    """A finished sb3-ppo run with a seed, an env argument and --no-randomize."""
    out = tmp_path_factory.mktemp("earlier") / "run"
    argv = ["train", ENV_ID, "--out", str(out), "--seed", "3", "--no-randomize",
            "--env-arg", "reward__joint_pos_weight=0.7", *TINY]  # fmt: skip
    assert main(argv) == 0
    return out


@NO_CUDA
@pytest.mark.parametrize("trainer", ["sb3-ppo", "torchrl-ppo"])
def test_a_set_device_is_checked_before_the_folder_is_written(tmp_path, capsys, trainer):
    if trainer == "torchrl-ppo":
        pytest.importorskip("torchrl")
    out = tmp_path / "run"
    argv = ["train", ENV_ID, "--trainer", trainer, "--out", str(out), *TINY, "--set",
            "device=cuda:0"]  # fmt: skip
    assert main(argv) == 2
    assert _one_line_error(capsys) == (
        "error: the config's device cuda:0: this machine has no CUDA device (use cpu)"
    )
    assert not out.exists()


@pytest.mark.parametrize(
    "source",
    [
        ("toml", "[env_kwargs]\nnot_a_key = 1\n"),
        ("set", 'env_kwargs={"num_envs": 3}'),
    ],
)
def test_config_env_kwargs_are_checked_like_env_args(tmp_path, capsys, source):
    out = tmp_path / "run"
    kind, text = source
    extra = ["--set", text]
    if kind == "toml":
        path = tmp_path / "cfg.toml"
        path.write_text(text)
        extra = ["--config", str(path)]
    assert main(["train", ENV_ID, "--out", str(out), *TINY, *extra]) == 2
    err = _one_line_error(capsys)
    assert ("not_a_key" in err) if kind == "toml" else ("num_envs" in err)
    assert not out.exists()


def test_a_runs_config_json_reruns_it(tmp_path, earlier):
    again = tmp_path / "again"
    assert main(["train", ENV_ID, "--config", str(earlier / "config.json"), "--out",
                 str(again), "--no-progress"]) == 0  # fmt: skip
    first, second = (json.loads((p / "config.json").read_text()) for p in (earlier, again))
    for key in ("trainer", "env_id", "seed", "steps", "config", "env_kwargs", "trained_steps"):
        assert second[key] == first[key], key
    assert first["seed"] == 3 and first["env_kwargs"]["randomize"] is False


def test_flags_win_over_a_runs_config_json(tmp_path, earlier):
    again = tmp_path / "again"
    argv = ["train", ENV_ID, "--config", str(earlier / "config.json"), "--out", str(again),
            "--no-progress", "--seed", "5", "--randomize", "--set", "learning_rate=0.001"]  # fmt: skip
    assert main(argv) == 0
    record = json.loads((again / "config.json").read_text())
    assert record["seed"] == 5 and record["env_kwargs"]["randomize"] is True
    assert record["config"]["learning_rate"] == 0.001
    assert record["env_kwargs"]["reward__joint_pos_weight"] == 0.7


def test_a_runs_config_json_refuses_another_trainer(tmp_path, capsys, earlier):
    config = earlier / "config.json"
    argv = ["train", ENV_ID, "--trainer", "torchrl-ppo", "--config", str(config), "--out",
            str(tmp_path / "x"), "--no-progress"]  # fmt: skip
    assert main(argv) == 2
    assert _one_line_error(capsys) == (
        f"error: --config {config} is the config.json of a sb3-ppo run, not of torchrl-ppo; "
        "drop --trainer torchrl-ppo or pass another --config"
    )


def test_a_config_randomize_is_not_overridden_by_the_default(tmp_path):
    path = tmp_path / "cfg.toml"
    path.write_text("[env_kwargs]\nrandomize = false\n")
    out = tmp_path / "run"
    assert main(["train", ENV_ID, "--out", str(out), "--config", str(path), *TINY]) == 0
    assert json.loads((out / "config.json").read_text())["env_kwargs"]["randomize"] is False


def test_distill_records_the_teacher_resolved(tmp_path, monkeypatch, earlier):
    monkeypatch.chdir(earlier.parent)
    out = tmp_path / "student"
    argv = ["distill", ENV_ID, "--teacher", earlier.name, "--out", str(out), "--steps", "64",
            "--no-progress", "--no-randomize", "--set", "num_envs=4", "--set",
            "rollout_steps=16", "--set", "hidden_sizes=[16]"]  # fmt: skip
    assert main(argv) == 0
    record = json.loads((out / "config.json").read_text())
    assert record["config"]["teacher"] == str(earlier.resolve())
    monkeypatch.chdir(tmp_path)  # elsewhere, the run's config.json still finds its teacher
    again = tmp_path / "again"
    assert main(["train", ENV_ID, "--config", str(out / "config.json"), "--out", str(again),
                 "--no-progress"]) == 0  # fmt: skip
    rerun = json.loads((again / "config.json").read_text())
    assert rerun["trainer"] == "dagger" and rerun["config"] == record["config"]
