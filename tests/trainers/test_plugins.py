"""Trainer plug-ins: a third-party package's entry point is found by `mimic train --trainer`."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import pytest

from mimic_cli.main import main
from mimic_envs.envs.synthetic import trot_reference
from mimic_envs.references import write_npz_atomic
from mimic_envs.trainers import available_trainers, get_trainer

TOY_TRAINER = '''
"""A toy trainer plug-in: writes a policy that always returns the zero action."""
from pathlib import Path
from dataclasses import dataclass

import numpy as np

from mimic_envs.trainers.base import Trainer, TrainResult, write_policy_info, write_run_config


@dataclass(frozen=True)
class ToyConfig:
    total_steps: int = 10
    """Steps to pretend to train for."""


class ZeroPolicy:
    def __init__(self, env_id, obs_mode):
        self.env_id, self.obs_mode = env_id, obs_mode

    def act(self, obs):
        return np.zeros(12, dtype=np.float32)


class ToyTrainer(Trainer):
    name = "toy"
    config_class = ToyConfig

    def train(self, env_id, config, out_dir, *, seed=0, steps=None, env_kwargs=None, progress=True):
        out_dir = Path(out_dir)
        write_run_config(out_dir, self.name, env_id, seed, steps or config.total_steps, config,
                         env_kwargs=env_kwargs)
        write_policy_info(out_dir / "policy", self.name, env_id, "teacher", env_kwargs=env_kwargs)
        return TrainResult(out_dir, out_dir / "policy", steps or config.total_steps, 0.01)

    def load_policy(self, policy_dir):
        import json
        info = json.loads((Path(policy_dir) / "policy.json").read_text())
        return ZeroPolicy(info["env_id"], info["obs_mode"])
'''


@pytest.fixture
def toy_plugin(tmp_path, monkeypatch):
    """Install a tiny distribution `toy-trainers` with an entry point, via a .dist-info folder."""
    site = tmp_path / "site"
    (site / "toy_trainers").mkdir(parents=True)
    (site / "toy_trainers" / "__init__.py").write_text(textwrap.dedent(TOY_TRAINER))
    dist = site / "toy_trainers-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: toy-trainers\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[mimic_envs.trainers]\ntoy = toy_trainers:ToyTrainer\n")
    monkeypatch.syspath_prepend(str(site))
    return site


def test_builtin_trainers_are_listed():
    assert {"sb3-ppo", "torchrl-ppo", "dagger"} <= set(available_trainers())


@pytest.mark.parametrize("name", ["sb3-ppo", "torchrl-ppo", "dagger"])
def test_builtin_trainer_configs_document_every_field(name):
    """`mimic train --set` keys are these fields: each has a docstring saying what it does."""
    from field_docs import undocumented_fields

    assert undocumented_fields(get_trainer(name).config_class) == []


def test_entry_point_trainer_is_found(toy_plugin):
    assert available_trainers()["toy"] == "toy_trainers:ToyTrainer"
    assert get_trainer("toy").name == "toy"


def test_mimic_train_finds_plugin_and_eval_loads_its_policy(toy_plugin, tmp_path, capsys):
    ref = write_npz_atomic(trot_reference("go2"), tmp_path / "trot.npz")
    out = tmp_path / "run"
    args = ["train", "MimicGo2-Custom-v0", "--trainer", "toy", "--out", str(out), "--no-progress"]
    # the Custom env needs its reference: the trainer gets it through --set-env
    assert main([*args, "--env-arg", f"reference={ref}"]) == 0
    assert json.loads((out / "config.json").read_text())["trainer"] == "toy"
    capsys.readouterr()
    assert (
        main(
            [
                "eval",
                "MimicGo2-Custom-v0",
                "--policy",
                str(out),
                "--episodes",
                "1",
                "--robustness-episodes",
                "0",
                "--json",
            ]
        )
        == 0
    )
    figures = json.loads(capsys.readouterr().out)
    assert figures["trainer"] == "toy" and figures["E_JR"] is not None


def test_plugin_found_in_a_new_process(toy_plugin):
    env = {
        **os.environ,
        "PYTHONPATH": f"{toy_plugin}{os.pathsep}{os.environ.get('PYTHONPATH', '')}",
    }
    code = "from mimic_envs.trainers import get_trainer; print(get_trainer('toy').name)"
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "toy"


def test_unknown_trainer_lists_installed(capsys):
    assert main(["train", "MimicGo2-Custom-v0", "--trainer", "nope"]) == 2
    err = capsys.readouterr().err
    assert "unknown trainer 'nope'; installed:" in err and "sb3-ppo" in err


def test_unknown_env_id(capsys):
    assert main(["train", "MimicGo2-Nope-v0"]) == 2
    assert "unknown env id 'MimicGo2-Nope-v0'" in capsys.readouterr().err


def test_bad_env_arg_is_one_line_error_before_training(capsys):
    code = main(
        ["train", "MimicGo2-Trot-v0", "--env-arg", 'reward__joint_pos_weight="x"', "--no-progress"]
    )
    assert code == 2
    err = capsys.readouterr().err
    assert err.startswith("error: config reward__joint_pos_weight must be float, got 'x'")
    assert "Traceback" not in err
