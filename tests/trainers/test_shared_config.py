"""The trainers' shared scaffolding: one set of PPO keys, the retired names refused with the
new one, every config field documented, the run folder's schedule and records, one loader."""

from __future__ import annotations

import ast
import dataclasses
import inspect
import itertools
import json

import pytest

pytest.importorskip("torch")

import torch

from mimic_cli.main import main
from mimic_envs import trainers
from mimic_envs.trainers.networks import build_mlp
from mimic_envs.trainers.ppo_config import RENAMED_PPO_KEYS, PPOConfig
from mimic_envs.trainers.run_folder import RunFolder
from mimic_envs.trainers.torch_policy import (
    TorchMLPPolicy,
    load_torch_policy,
    policy_weights,
    save_torch_policy,
)

PPO_TRAINERS = ("sb3-ppo", "torchrl-ppo")


def _field_docstrings(cls: type) -> dict[str, str]:
    """Attribute docstrings (the string right after each field) of ``cls`` and its bases."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        body = ast.parse(inspect.getsource(klass)).body[0].body
        for stmt, nxt in itertools.pairwise(body):
            if (
                isinstance(stmt, ast.AnnAssign)
                and isinstance(nxt, ast.Expr)
                and isinstance(nxt.value, ast.Constant)
                and isinstance(nxt.value.value, str)
            ):
                docs[stmt.target.id] = nxt.value.value
    return docs


def test_ppo_trainers_take_the_same_keys():
    keys = [
        {f.name for f in dataclasses.fields(trainers.get_trainer(n).config_class)}
        for n in PPO_TRAINERS
    ]
    shared = {f.name for f in dataclasses.fields(PPOConfig)}
    assert shared <= keys[0] and shared <= keys[1]
    # what one has beyond the shared set is a library knob, not a PPO hyperparameter
    assert keys[0] - shared == set()
    assert keys[1] - shared == {"num_workers", "obs_norm_steps", "backend"}


@pytest.mark.parametrize("name", [*PPO_TRAINERS, "dagger"])
def test_every_config_field_is_documented(name):
    cls = trainers.get_trainer(name).config_class
    docs = _field_docstrings(cls)
    missing = [f.name for f in dataclasses.fields(cls) if not docs.get(f.name, "").strip()]
    assert not missing, f"{cls.__name__} fields without a docstring: {missing}"


@pytest.mark.parametrize("name", PPO_TRAINERS)
@pytest.mark.parametrize("old", ["n_envs", "n_steps", "batch_size", "clip_range", "net_arch",
                                 "frames_per_batch", "epochs", "entropy_coef"])  # fmt: skip
def test_a_library_name_is_refused_with_the_new_key(name, old):
    new = RENAMED_PPO_KEYS[old].split()[0]
    with pytest.raises(ValueError, match=f"key '{old}' was renamed: use {new}") as err:
        trainers.get_trainer(name).make_config("MimicGo2-Trot-v0", {old: 1})
    assert "\n" not in str(err.value)


def test_cli_refuses_an_old_key_in_one_line(capsys):
    assert main(["train", "MimicGo2-Trot-v0", "--set", "n_envs=4", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "'n_envs' was renamed: use num_envs" in err and "Traceback" not in err


def test_the_old_dummy_vec_env_names_serial(tmp_path):
    tr = trainers.get_trainer("sb3-ppo")
    with pytest.raises(ValueError, match="'dummy' is now 'serial'"):
        tr.train("MimicGo2-Trot-v0", tr.make_config("MimicGo2-Trot-v0", {"vec_env": "dummy"}),
                 tmp_path, steps=8, progress=False)  # fmt: skip


def test_env_kwargs_field_merges_under_the_train_argument(tmp_path):
    cfg = trainers.get_trainer("torchrl-ppo").make_config(
        "MimicGo2-Trot-v0", {"env_kwargs": {"randomize": True, "reward__joint_pos_weight": 1.0}}
    )
    run = RunFolder("torchrl-ppo", "MimicGo2-Trot-v0", tmp_path, cfg, steps=10,
                    env_kwargs={"randomize": False}, progress=False, tensorboard=False)  # fmt: skip
    assert run.env_kwargs == {"randomize": False, "reward__joint_pos_weight": 1.0}


def test_run_folder_schedule_and_records(tmp_path):
    cfg = dataclasses.replace(PPOConfig(), checkpoint_every=100, time_budget_s=None)
    run = RunFolder("x", "MimicGo2-Trot-v0", tmp_path, cfg, seed=3, steps=250, progress=False,
                    tensorboard=False).start()  # fmt: skip
    assert json.loads((tmp_path / "config.json").read_text())["steps"] == 250
    due = []
    for _ in range(6):
        run.advance(64)
        due.append(run.checkpoint_due())
    assert due == [False, True, False, True, True, False]  # 128 >= 100, 256 >= 200, 320 >= 300
    assert run.checkpoint_folder() == tmp_path / "checkpoints" / "step_384"
    assert run.checkpoint_folder().is_dir()
    result = run.finish({"a": 1.0})
    record = json.loads((tmp_path / "config.json").read_text())
    assert record["trained_steps"] == result.env_steps == 384
    assert record["config"]["total_steps"] == 250 and record["seconds"] >= 0
    assert result.policy_dir == tmp_path / "policy" and "perf/steps_per_sec" in result.metrics


def test_time_budget():
    run = RunFolder("x", "e", "/nonexistent", dataclasses.replace(PPOConfig(), time_budget_s=0.0),
                    steps=1, progress=False, tensorboard=False)  # fmt: skip
    assert run.out_of_time()


@pytest.mark.parametrize("head", ["tanh", "clip"])
def test_one_loader_for_the_torch_policies(tmp_path, head):
    torch.manual_seed(0)
    net = build_mlp(5, (8,), 4 if head == "tanh" else 2)
    weights = policy_weights(net, head=head, obs_loc=torch.zeros(5), obs_scale=torch.ones(5),
                             obs_clip=5.0, hidden_sizes=(8,), action_low=-torch.ones(2),
                             action_high=torch.ones(2))  # fmt: skip
    save_torch_policy(tmp_path / "policy", "w.pt", weights, trainer="torchrl-ppo",
                      env_id="MimicGo2-Trot-v0", obs_mode="teacher")  # fmt: skip
    policy = load_torch_policy(tmp_path)  # the run folder finds policy/
    assert isinstance(policy, TorchMLPPolicy) and policy.head == head
    action = policy.act(torch.randn(3, 5).numpy())
    assert action.shape == (3, 2) and abs(action).max() <= 1.0
    assert trainers.policy_folder(tmp_path) == tmp_path / "policy"
    assert "_dir" not in trainers.read_policy_info(tmp_path)
