"""What every policy folder of a run records: the reference the run trained on (taken once,
as the envs are built), and the checks a run makes before it starts."""

from __future__ import annotations

import json

import pytest

from mimic_envs import trainers
from mimic_envs.envs import reference_record as records
from mimic_envs.trainers.base import device_problem

ENV_ID = "MimicGo2-Trot-v0"
SMALL = {"num_envs": 4, "num_steps": 16, "minibatch_size": 32, "update_epochs": 1,
         "hidden_sizes": [16], "checkpoint_every": 64}  # fmt: skip


def test_every_policy_folder_records_the_reference_taken_when_the_run_started(
    tmp_path, monkeypatch
):
    """A reference saved into the registry during a run changes what the id names, not what
    the run trained on."""
    first = records.reference_record(ENV_ID)
    later = records.reference_record("MimicGo2-Bound-v0")
    calls = []

    def record(env_id, env_kwargs=None):
        calls.append(env_id)
        return first if len(calls) == 1 else later

    monkeypatch.setattr(records, "reference_record", record)
    trainer = trainers.get_trainer("torchrl-ppo")
    config = trainer.make_config(ENV_ID, {**SMALL, "obs_norm_steps": 64})
    trainer.train(ENV_ID, config, tmp_path / "run", steps=192, progress=False,
                  env_kwargs={"randomize": False})  # fmt: skip
    folders = [*(tmp_path / "run" / "checkpoints").iterdir(), tmp_path / "run" / "policy"]
    assert len(folders) >= 3
    for folder in folders:
        recorded = json.loads((folder / "policy.json").read_text())["reference"]
        assert recorded["fingerprint"] == first["fingerprint"], folder


@pytest.mark.parametrize("name", ["sb3-ppo", "torchrl-ppo"])  # (dagger: RunFolder.prepare too)
def test_a_run_refuses_another_autoreset_mode_before_it_starts(tmp_path, name):
    trainer = trainers.get_trainer(name)
    config = trainer.make_config(ENV_ID, {})
    with pytest.raises(ValueError, match="the trainers run SAME_STEP autoreset"):
        trainer.train(ENV_ID, config, tmp_path / "run", steps=64, progress=False,
                      env_kwargs={"autoreset_mode": "NextStep"})  # fmt: skip
    assert not (tmp_path / "run").exists()


def test_sb3s_auto_device_is_a_device():
    assert device_problem("auto") is None
    assert device_problem("cpu") is None
    assert "no CUDA" in (device_problem("cuda:0") or "no CUDA")


@pytest.mark.parametrize("key", ["gamma", "gae_lambda"])
def test_a_discount_outside_zero_to_one_is_refused(key):
    with pytest.raises(ValueError, match=rf"{key} must be in \[0, 1\], got 1.5"):
        trainers.get_trainer("sb3-ppo").make_config(ENV_ID, {key: 1.5})


def test_train_without_a_config_takes_the_trainers_defaults(tmp_path):
    result = trainers.get_trainer("torchrl-ppo").train(
        ENV_ID, None, tmp_path / "run", steps=64, progress=False, env_kwargs={"randomize": False}
    )
    assert result.env_steps >= 64
