"""A training update that diverges (NaN or inf losses or weights) stops the run with one clear
line before anything of it is saved, in every torch trainer; and the trainers give the
caller's torch settings back however ``train()`` ends."""

from __future__ import annotations

import re
import zipfile
from pathlib import Path

import pytest

pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")
pytest.importorskip("torchrl")

import torch

from mimic_cli.main import main
from mimic_envs import trainers
from mimic_envs.trainers.base import latest_checkpoint
from mimic_envs.trainers.torch_policy import TrainingDiverged, update_problem

ENV_ID = "MimicGo2-Trot-v0"
UPDATE = 128  # env steps per update: 2 robots x 64 steps, two Adam steps of 64 rows each
PPO = {"num_envs": 2, "num_steps": 64, "minibatch_size": 64, "update_epochs": 1,
       "hidden_sizes": [16], "lr_schedule": "constant", "checkpoint_every": UPDATE}  # fmt: skip
CONFIGS = {"sb3-ppo": PPO, "torchrl-ppo": {**PPO, "obs_norm_steps": 64}}
EXPLODE = {"learning_rate": 1e6, "max_grad_norm": 1e9}  # the review's settings


def _train(name: str, out: Path, steps: int = 3 * UPDATE, **changes):
    trainer = trainers.get_trainer(name)
    config = trainer.make_config(ENV_ID, {**CONFIGS[name], **changes})
    return trainer.train(ENV_ID, config, out, steps=steps, progress=False)


def _poison_adam_after(monkeypatch, good_steps: int) -> None:
    """Every Adam step after the first ``good_steps`` leaves all its parameters NaN."""
    original = torch.optim.Adam.step
    calls = [0]

    def step(self, *args, **kwargs):
        out = original(self, *args, **kwargs)
        calls[0] += 1
        if calls[0] > good_steps:
            with torch.no_grad():
                for group in self.param_groups:
                    for p in group["params"]:
                        p.fill_(float("nan"))
        return out

    monkeypatch.setattr(torch.optim.Adam, "step", step)


def _saved_weights(folder: Path) -> list[torch.Tensor]:
    """The network weights saved in a policy folder of either PPO trainer."""
    if (folder / "actor.pt").is_file():
        return list(torch.load(folder / "actor.pt", weights_only=True)["state_dict"].values())
    with zipfile.ZipFile(folder / "model.zip") as archive, archive.open("policy.pth") as fh:
        return list(torch.load(fh, weights_only=True).values())


def test_update_problem_names_the_first_non_finite_thing():
    net = torch.nn.Linear(2, 2)
    assert update_problem({"policy_loss": 0.5}, [("actor", net)]) == ""
    assert update_problem({"policy_loss": float("nan")}, [("actor", net)]) == "policy_loss nan"
    with torch.no_grad():
        net.bias[0] = float("inf")
    assert update_problem({"value_loss": 1.0}, [("critic", net)]) == (
        "non-finite weights in the critic"
    )


@pytest.fixture
def caller_threads():
    """The caller's torch settings: 3 threads, argument validation on; restored after."""
    threads = torch.get_num_threads()
    validate = torch.distributions.Distribution._validate_args
    torch.set_num_threads(3)
    torch.distributions.Distribution.set_default_validate_args(True)
    yield 3
    torch.set_num_threads(threads)
    torch.distributions.Distribution.set_default_validate_args(validate)


@pytest.mark.parametrize("name", ["sb3-ppo", "torchrl-ppo"])
def test_exploding_step_size_stops_at_the_first_update(name, tmp_path, caller_threads):
    with pytest.raises(TrainingDiverged) as err:
        _train(name, tmp_path / "run", **EXPLODE)
    message = str(err.value)
    assert "\n" not in message and "tensor(" not in message
    match = re.match(rf"{name} update (\d+) \(at (\d+) env steps\) diverged \(.+\); lower "
                     "learning_rate or max_grad_norm$", message)  # fmt: skip
    assert match, message
    update, steps = int(match[1]), int(match[2])
    assert steps == update * UPDATE
    latest = latest_checkpoint(tmp_path / "run")  # the updates before, each checkpointed
    assert (latest.name if latest else None) == (f"step_{steps - UPDATE}" if update > 1 else None)
    assert not (tmp_path / "run" / "policy" / "policy.json").exists()
    assert torch.get_num_threads() == caller_threads
    assert torch.distributions.Distribution._validate_args is True


@pytest.mark.parametrize("name", ["sb3-ppo", "torchrl-ppo"])
def test_the_last_good_checkpoint_stays_the_latest(name, tmp_path, monkeypatch):
    _poison_adam_after(monkeypatch, good_steps=2)  # update 1 good, update 2 NaN
    with pytest.raises(TrainingDiverged, match=f"^{name} update 2 \\(at {2 * UPDATE} env"):
        _train(name, tmp_path / "run")
    run = tmp_path / "run"
    assert latest_checkpoint(run) == run / "checkpoints" / f"step_{UPDATE}"
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == [f"step_{UPDATE}"]
    assert not (run / "policy" / "policy.json").exists()
    assert all(torch.isfinite(w).all() for w in _saved_weights(latest_checkpoint(run)))


def test_dagger_stops_on_a_diverged_update(tmp_path, monkeypatch, caller_threads):
    teacher = tmp_path / "teacher"
    _train("sb3-ppo", teacher, steps=UPDATE)
    _poison_adam_after(monkeypatch, good_steps=2)  # iteration 1: 128 rows, 2 minibatches
    dagger = trainers.get_trainer("dagger")
    config = dagger.make_config(ENV_ID, {"teacher": str(teacher), "num_envs": 2,
                                         "rollout_steps": 64, "bc_epochs": 1,
                                         "minibatch_size": 64, "hidden_sizes": [16],
                                         "checkpoint_every": UPDATE})  # fmt: skip
    with pytest.raises(TrainingDiverged, match=r"^dagger update 2 .*lower learning_rate$"):
        dagger.train(ENV_ID, config, tmp_path / "student", steps=3 * UPDATE, progress=False)
    assert latest_checkpoint(tmp_path / "student").name == f"step_{UPDATE}"
    assert torch.get_num_threads() == caller_threads


def test_mimic_train_prints_one_error_line_and_keeps_the_run_it_would_replace(tmp_path, capsys):
    out = tmp_path / "run"
    _train("torchrl-ppo", out, steps=UPDATE)  # a good run, which --overwrite would replace
    good = (out / "policy" / "actor.pt").read_bytes()
    argv = ["train", ENV_ID, "--trainer", "torchrl-ppo", "--steps", str(2 * UPDATE), "--out",
            str(out), "--overwrite", "--no-progress", "--set", "num_envs=2", "--set",
            "num_steps=64", "--set", "minibatch_size=64", "--set", "obs_norm_steps=64",
            "--set", "hidden_sizes=[16]", "--set", "learning_rate=1e6", "--set",
            "max_grad_norm=1e9", "--set", "lr_schedule=constant"]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert re.match(r"error: torchrl-ppo update 1 \(at 128 env steps\) diverged", err[-1])
    assert (out / "policy" / "actor.pt").read_bytes() == good  # the earlier run is back


def test_a_finished_run_gives_the_threads_back(tmp_path, caller_threads):
    _train("torchrl-ppo", tmp_path / "run", steps=UPDATE)  # torch_threads 1 while it ran
    assert torch.get_num_threads() == caller_threads
    assert torch.distributions.Distribution._validate_args is True  # torchrl-ppo turns it off
