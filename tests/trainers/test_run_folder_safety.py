"""A run that fails to start leaves its folder as it was (an earlier run under --overwrite
included); RunFolder.log writes tb/progress.csv for every trainer; torchrl-ppo's loss tags are
CleanRL's."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import pytest

pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

import torch

from mimic_cli.main import main
from mimic_envs import trainers
from mimic_envs.trainers.ppo_config import PPOConfig
from mimic_envs.trainers.run_folder import PROGRESS_CSV, RunFolder
from mimic_envs.training_curves import read_progress

ENV_ID = "MimicGo2-Trot-v0"
TINY = {"num_envs": 4, "num_steps": 16, "minibatch_size": 32, "update_epochs": 1,
        "hidden_sizes": [16], "checkpoint_every": 0}  # fmt: skip
NO_CUDA = pytest.mark.skipif(torch.cuda.is_available(), reason="needs a machine without CUDA")


def _tree(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` with its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


@pytest.fixture(scope="module")
def earlier(tmp_path_factory) -> Path:
    """A finished sb3-ppo run (its folder is copied by each test that overwrites it)."""
    out = tmp_path_factory.mktemp("earlier") / "run"
    trainer = trainers.get_trainer("sb3-ppo")
    trainer.train(ENV_ID, trainer.make_config(ENV_ID, TINY), out, steps=64,
                  env_kwargs={"randomize": False}, progress=False)  # fmt: skip
    return out


def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def _bad_npz(tmp_path: Path) -> Path:
    bad = tmp_path / "bad.npz"
    bad.write_text("garbage\n")
    return bad


@pytest.mark.parametrize(
    "name, overrides, env_kwargs",
    [
        ("sb3-ppo", {}, {"reference": "BAD"}),
        ("sb3-ppo", {}, {"robot": "go2w", "reference": "SWAY"}),
        ("torchrl-ppo", {"obs_norm_steps": 64}, {"reference": "BAD"}),
        pytest.param("torchrl-ppo", {"device": "cuda:0"}, {}, marks=NO_CUDA),
        pytest.param("sb3-ppo", {"device": "cuda:0"}, {}, marks=NO_CUDA),
        ("dagger", {"teacher": "EARLIER"}, {"reference": "BAD"}),
    ],
)
def test_a_failed_start_under_overwrite_keeps_the_earlier_run(
    tmp_path, earlier, reference_path, name, overrides, env_kwargs
):
    out = _copy(earlier, tmp_path / "run")
    before = _tree(out)
    swap = {"BAD": str(_bad_npz(tmp_path)), "SWAY": str(reference_path)}
    env_kwargs = {k: swap.get(v, v) for k, v in env_kwargs.items()}
    overrides = {k: str(earlier) if v == "EARLIER" else v for k, v in overrides.items()}
    trainer = trainers.get_trainer(name)
    sizes = TINY if name != "dagger" else {"num_envs": 4, "rollout_steps": 16, "hidden_sizes": [16]}
    config = trainer.make_config(ENV_ID, {**sizes, **overrides})
    with pytest.raises(ValueError):
        trainer.train(ENV_ID, config, out, steps=64, env_kwargs=env_kwargs, progress=False,
                      overwrite=True)  # fmt: skip
    assert _tree(out) == before


def test_a_failed_start_in_a_new_folder_leaves_nothing(tmp_path, capsys):
    out = tmp_path / "new"
    argv = ["train", ENV_ID, "--out", str(out), "--steps", "64", "--no-progress",
            "--no-randomize", *(a for k, v in TINY.items() for a in ("--set", f"{k}={v}"))]  # fmt: skip
    bad = ["--env-arg", f"reference={_bad_npz(tmp_path)}"]
    assert main([*argv, *bad]) == 2
    err = capsys.readouterr().err.strip()
    assert err.splitlines() == [err] and "bad.npz" in err
    assert not out.exists()
    assert main(argv) == 0  # the retry is not refused
    assert (out / "policy" / "policy.json").is_file()


def test_overwrite_replaces_the_earlier_run_once_started(tmp_path, earlier):
    out = _copy(earlier, tmp_path / "run")
    (out / "checkpoints" / "step_999").mkdir()  # the earlier run's: gone after the new start
    (out / "notes.txt").write_text("mine")  # not a run entry: stays
    cfg = dataclasses.replace(PPOConfig(), checkpoint_every=0)
    run = RunFolder("x", ENV_ID, out, cfg, steps=10, progress=False, tensorboard=False,
                    overwrite=True)  # fmt: skip
    before = _tree(out)
    run.prepare()
    assert _tree(out) == before  # nothing changes before the run has started
    run.open()  # the earlier run is moved aside until this one has a checkpoint
    (aside,) = out.glob(".replaced-*")
    assert (aside / "checkpoints" / "step_999").is_dir()
    assert json.loads((out / "config.json").read_text())["trainer"] == "x"
    run.finish()
    assert sorted(p.name for p in out.iterdir()) == ["config.json", "notes.txt"]


def test_prepare_refuses_a_used_folder_without_overwrite(tmp_path, earlier):
    out = _copy(earlier, tmp_path / "run")
    run = RunFolder("x", ENV_ID, out, PPOConfig(), steps=10, progress=False, tensorboard=False)
    with pytest.raises(FileExistsError, match="already holds a run"):
        run.prepare()


def test_log_writes_progress_csv_with_env_steps(tmp_path):
    pytest.importorskip("torch.utils.tensorboard")
    run = RunFolder("x", ENV_ID, tmp_path, PPOConfig(), steps=1000, progress=False).start()
    run.advance(64)
    run.log({"charts/step_reward": 0.5})
    run.advance(64)
    run.log({"charts/step_reward": 0.6, "charts/episode_length": 30.0})  # a new column
    run.advance(64)
    run.log({"charts/step_reward": 0.7})
    run.close()
    cols = read_progress(tmp_path / "tb" / PROGRESS_CSV)
    assert cols["time/total_timesteps"] == [64.0, 128.0, 192.0]
    assert cols["charts/step_reward"] == [0.5, 0.6, 0.7]
    length = cols["charts/episode_length"]
    assert length[1] == 30.0 and all(v != v for v in (length[0], length[2]))  # NaN: not logged


def test_torchrl_loss_tags_are_cleanrl_names():
    pytest.importorskip("torchrl")
    from mimic_envs.trainers.torchrl_ppo import _LOSS_NAMES

    assert _LOSS_NAMES["loss_objective"] == "policy_loss"
    assert _LOSS_NAMES["loss_critic"] == "value_loss"
    assert _LOSS_NAMES["clip_fraction"] == "clipfrac"
    assert _LOSS_NAMES["entropy"] == "entropy"
    assert {"approx_kl", "explained_variance"} <= set(_LOSS_NAMES.values())
