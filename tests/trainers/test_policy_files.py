"""Run folders and policy files: a re-run into a used folder is refused (or replaces it whole
with overwrite), every checkpoint is a policy folder, corrupt files are one clear error, the
loaded policies carry their env arguments, and exports never replace a training record."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

import torch

from mimic_cli.main import main
from mimic_envs import trainers
from mimic_envs.trainers.networks import build_mlp
from mimic_envs.trainers.torch_policy import policy_weights, save_torch_policy

ENV_ID = "MimicGo2-Trot-v0"
TINY_SB3 = {"num_envs": 4, "num_steps": 32, "minibatch_size": 64, "update_epochs": 1,
            "hidden_sizes": (32, 32), "checkpoint_every": 128}  # fmt: skip


def train_sb3(out: Path, **overrides) -> trainers.TrainResult:
    sb3 = trainers.get_trainer("sb3-ppo")
    config = sb3.make_config(ENV_ID, {**TINY_SB3, **overrides.pop("config", {})})
    return sb3.train(ENV_ID, config, out, steps=256, progress=False,
                     env_kwargs={"randomize": False}, **overrides)  # fmt: skip


@pytest.fixture(scope="module")
def sb3_run(tmp_path_factory) -> Path:
    """A tiny sb3-ppo run (normalizer on), checkpoints after 128 and 256 env steps."""
    out = tmp_path_factory.mktemp("sb3") / "run"
    train_sb3(out)
    return out


@pytest.fixture
def torch_policy_dir(tmp_path) -> Path:
    """A torchrl-ppo policy folder with random weights (no training)."""
    env = gym.make(f"mimic_envs:{ENV_ID}")
    obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]
    env.close()
    net = build_mlp(obs_dim, (16,), 2 * act_dim)
    weights = policy_weights(net, head="tanh", obs_loc=torch.zeros(obs_dim),
                             obs_scale=torch.ones(obs_dim), obs_clip=5.0, hidden_sizes=(16,),
                             action_low=-torch.ones(act_dim), action_high=torch.ones(act_dim))  # fmt: skip
    folder = tmp_path / "torch_policy"
    save_torch_policy(folder, "actor.pt", weights, trainer="torchrl-ppo", env_id=ENV_ID,
                      obs_mode="teacher",
                      env_kwargs={"obs_mode": "teacher", "randomize": False})  # fmt: skip
    return folder


def copy_policy(sb3_run: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(sb3_run / "policy", tmp_path / "copy"))


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    assert err.startswith("error: ")
    return err


# --- 1. a used run folder --------------------------------------------------------------------


def test_training_into_a_used_folder_is_refused_and_overwrite_replaces_it(sb3_run, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(sb3_run, out)
    before = (out / "config.json").read_text()
    with pytest.raises(FileExistsError, match=f"run folder {out} already holds a run .*overwrite"):
        train_sb3(out)
    assert (out / "config.json").read_text() == before  # nothing touched
    (out / "notes.txt").write_text("mine")
    train_sb3(out, overwrite=True,
              config={"normalize_obs": False, "checkpoint_every": 0})  # fmt: skip
    assert not (out / "policy" / "obs_norm.npz").exists()  # the earlier run's normalizer is gone
    assert [p.name for p in (out / "checkpoints").iterdir()] == ["step_256"]  # only the final
    assert len(list((out / "tb").glob("events.out.tfevents.*"))) == 1
    assert (out / "notes.txt").read_text() == "mine"  # files of no run stay
    assert trainers.load_policy(out)._mean is None


def test_prepare_run_folder(tmp_path):
    trainers.prepare_run_folder(tmp_path / "new")  # nothing there: fine
    (tmp_path / "checkpoints.json").write_text("{}")  # a file of no run (Eureka's record)
    trainers.prepare_run_folder(tmp_path)
    (tmp_path / "tb").mkdir()
    with pytest.raises(FileExistsError, match=r"already holds a run \(tb\)"):
        trainers.prepare_run_folder(tmp_path)
    with pytest.raises(FileExistsError, match=r"no config\.json of a mimic run"):
        trainers.prepare_run_folder(tmp_path, overwrite=True)  # not a mimic run: kept
    (tmp_path / "config.json").write_text('{"trainer": "sb3-ppo", "config": {}}')
    trainers.prepare_run_folder(tmp_path, overwrite=True)
    assert not (tmp_path / "tb").exists() and (tmp_path / "checkpoints.json").is_file()


def test_overwrite_never_deletes_the_teacher(sb3_run, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(sb3_run, out)
    dagger = trainers.get_trainer("dagger")
    config = dagger.make_config(ENV_ID, {"teacher": str(out / "policy")})
    with pytest.raises(ValueError, match="lies inside the run folder"):
        dagger.train(ENV_ID, config, out, steps=64, progress=False, overwrite=True)
    assert (out / "policy" / "model.zip").is_file()


def test_sb3_policy_trusts_the_recorded_normalize_obs(sb3_run, tmp_path):
    folder = copy_policy(sb3_run, tmp_path)
    info = json.loads((folder / "policy.json").read_text())
    info["config"]["normalize_obs"] = False  # a stale obs_norm.npz beside it is not applied
    (folder / "policy.json").write_text(json.dumps(info))
    assert trainers.load_policy(folder)._mean is None
    info["config"]["normalize_obs"] = True
    (folder / "policy.json").write_text(json.dumps(info))
    (folder / "obs_norm.npz").unlink()
    with pytest.raises(FileNotFoundError, match=r"normalize_obs=true but obs_norm\.npz is missing"):
        trainers.load_policy(folder)


# --- 2. checkpoints ----------------------------------------------------------------------------


def test_sb3_checkpoints_are_policy_folders(sb3_run, tmp_path, capsys):
    folders = sorted((sb3_run / "checkpoints").iterdir())
    assert [p.name for p in folders] == ["step_128", "step_256"]
    for folder in folders:
        assert {p.name for p in folder.iterdir()} == {
            "policy.json",
            "model.zip",
            "obs_norm.npz",
            "train_state.pt",
        }
        info = trainers.read_policy_info(folder)
        assert info["env_steps"] == int(folder.name.removeprefix("step_"))
        policy = trainers.load_policy(folder)
        assert policy._mean is not None and policy.act(np.zeros(policy._mean.shape)).shape == (12,)
    args = ["eval", ENV_ID, "--policy", str(folders[0]), "--episodes", "1",
            "--robustness-episodes", "0", "--json"]  # fmt: skip
    assert main(args) == 0
    assert json.loads(capsys.readouterr().out)["trainer"] == "sb3-ppo"
    pytest.importorskip("onnxruntime")
    assert main(["export", str(folders[0]), "-o", str(tmp_path / "ckpt.onnx")]) == 0


def test_torch_checkpoints_are_policy_folders(tmp_path):
    trl = trainers.get_trainer("torchrl-ppo")
    config = trl.make_config(ENV_ID, {"num_envs": 4, "num_steps": 32, "minibatch_size": 64,
                                      "update_epochs": 1, "hidden_sizes": (16,),
                                      "obs_norm_steps": 16, "checkpoint_every": 128})  # fmt: skip
    trl.train(ENV_ID, config, tmp_path / "trl", steps=256, progress=False)
    dagger = trainers.get_trainer("dagger")
    config = dagger.make_config(ENV_ID, {"num_envs": 4, "rollout_steps": 32, "bc_epochs": 1,
                                         "minibatch_size": 64, "hidden_sizes": (16,),
                                         "checkpoint_every": 128,
                                         "teacher": str(tmp_path / "trl")})  # fmt: skip
    dagger.train(ENV_ID, config, tmp_path / "dagger", steps=256, progress=False)
    for run, weights, mode in (("trl", "actor.pt", "teacher"), ("dagger", "student.pt", "student")):
        folders = sorted((tmp_path / run / "checkpoints").iterdir())
        assert [p.name for p in folders] == ["step_128", "step_256"]
        for folder in folders:
            resumable = {"train_state.pt"} if run == "trl" else set()
            assert {p.name for p in folder.iterdir()} == {"policy.json", weights, *resumable}
            policy = trainers.load_policy(folder)
            assert policy.obs_mode == mode and policy.env_kwargs["obs_mode"] == mode


def test_a_checkpoint_file_of_the_old_format_is_named(tmp_path):
    old = tmp_path / "step_4096.zip"
    old.write_bytes(b"PK")
    with pytest.raises(FileNotFoundError, match="is a file; pass the folder"):
        trainers.load_policy(old)


# --- 3. corrupt files --------------------------------------------------------------------------


def truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


@pytest.mark.parametrize(
    ("name", "spoil", "kind"),
    [
        ("model.zip", truncate, ""),
        ("obs_norm.npz", lambda p: p.write_bytes(b""), "EOFError"),
        ("policy.json", truncate, "JSONDecodeError"),
    ],
)
def test_corrupt_sb3_files_are_one_line(sb3_run, tmp_path, capsys, name, spoil, kind):
    folder = copy_policy(sb3_run, tmp_path)
    spoil(folder / name)
    with pytest.raises(ValueError, match=f"{folder / name} is unreadable or corrupt \\({kind}"):
        trainers.load_policy(folder)
    assert main(["export", str(folder), "-o", str(tmp_path / "x.onnx")]) == 2
    assert f"{folder / name} is unreadable or corrupt" in one_error_line(capsys)
    out = tmp_path / "student"
    assert main(["distill", ENV_ID, "--teacher", str(folder), "--out", str(out)]) == 2
    assert "re-export or retrain" in one_error_line(capsys)
    assert not out.exists()  # refused before the run folder was written


@pytest.mark.parametrize(
    ("spoil", "kind"),
    [(truncate, ""), (lambda p: p.write_bytes(b"garbage"), "UnpicklingError")],
)
def test_corrupt_torch_weights_are_one_line(torch_policy_dir, spoil, kind):
    spoil(torch_policy_dir / "actor.pt")
    message = f"{torch_policy_dir / 'actor.pt'} is unreadable or corrupt \\({kind}.*\\); re-export"
    with pytest.raises(ValueError, match=message):
        trainers.load_policy(torch_policy_dir)


def test_policy_json_must_name_its_trainer(torch_policy_dir):
    (torch_policy_dir / "policy.json").write_text('{"env_id": "x"}')
    with pytest.raises(ValueError, match="names no trainer, obs_mode"):
        trainers.read_policy_info(torch_policy_dir)


# --- 4. env_kwargs -----------------------------------------------------------------------------


def test_policies_carry_their_recorded_env_kwargs(sb3_run, torch_policy_dir):
    sb3 = trainers.load_policy(sb3_run)
    assert sb3.env_kwargs == trainers.read_policy_info(sb3_run)["env_kwargs"]
    assert sb3.env_kwargs == {"obs_mode": "teacher", "randomize": False}
    torch_policy = trainers.load_policy(torch_policy_dir)
    assert torch_policy.env_kwargs == {"obs_mode": "teacher", "randomize": False}
    env = gym.make(torch_policy.env_id, **torch_policy.env_kwargs)
    obs, _ = env.reset(seed=0)
    env.close()
    assert torch_policy.act(obs).shape == (12,)


# --- 5. export ---------------------------------------------------------------------------------


def test_exporting_a_teacher_warns_and_a_training_record_is_never_replaced(
    sb3_run, tmp_path, capsys
):
    pytest.importorskip("onnxruntime")
    from mimic_envs.export import export_policy
    from mimic_envs.onnx_policy import OnnxPolicy

    with pytest.warns(UserWarning, match="cannot be deployed"):
        result = export_policy(sb3_run, tmp_path / "t.onnx")
    assert json.loads(result.description_path.read_text())["deployable"] is False
    onnx = OnnxPolicy(result.model_path)
    assert onnx.env_kwargs == json.loads(result.description_path.read_text())["env_kwargs"]
    env = gym.make(onnx.env_id, **onnx.env_kwargs)  # the README's way: the trained env
    assert env.observation_space.shape == (onnx.obs_dim,)
    env.close()

    folder = copy_policy(sb3_run, tmp_path)
    record = (folder / "policy.json").read_text()
    capsys.readouterr()
    args = ["export", str(folder), "-o", str(folder / "teacher.onnx"), "--overwrite"]
    assert main(args) == 0
    assert capsys.readouterr().err.startswith("warning: this policy acts on obs_mode='teacher'")
    assert (folder / "policy.json").read_text() == record  # the description went beside it
    assert json.loads((folder / "teacher.json").read_text())["model_file"] == "teacher.onnx"
    assert trainers.load_policy(folder).obs_mode == "teacher"
    for extra in (["--description", str(folder / "policy.json")], []):
        out = folder / ("other.onnx" if extra else "model.zip")
        assert main(["export", str(folder), "-o", str(out), "--overwrite", *extra]) == 2
        assert "belongs to a training run's policy folder" in one_error_line(capsys)
    assert (folder / "policy.json").read_text() == record


# --- 6. --set types ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("trainer", "overrides", "message"),
    [
        ("sb3-ppo", {"learning_rate": "abc"}, "learning_rate must be a number, got 'abc'"),
        ("sb3-ppo", {"num_envs": True}, "num_envs must be an integer, got True"),
        ("sb3-ppo", {"hidden_sizes": [64, "a"]}, "hidden_sizes must be a list of an integer"),
        ("sb3-ppo", {"hidden_sizes": [64, 0]}, "hidden_sizes must be > 0"),
        ("torchrl-ppo", {"target_kl": "x"}, "target_kl must be a number or null"),
        ("dagger", {"minibatch_size": 0}, "minibatch_size must be > 0, got 0"),
        ("dagger", {"checkpoint_every": -1}, "checkpoint_every must be >= 0"),
        ("dagger", {"normalize_obs": "yes"}, "normalize_obs must be true or false"),
    ],
)
def test_overrides_are_type_checked(trainer, overrides, message):
    with pytest.raises(ValueError, match=message):
        trainers.get_trainer(trainer).make_config(ENV_ID, overrides)


def test_overrides_of_the_right_type_pass():
    cfg = trainers.get_trainer("sb3-ppo").make_config(
        ENV_ID, {"learning_rate": 1, "target_kl": None, "num_threads": None, "hidden_sizes": [8]}
    )
    assert cfg.learning_rate == 1.0 and isinstance(cfg.learning_rate, float)
    assert cfg.target_kl is None and cfg.hidden_sizes == (8,)


def test_bad_set_values_leave_no_run_folder(sb3_run, tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", ENV_ID, "--set", "learning_rate=abc", "--out", str(out)]) == 2
    assert "learning_rate must be a number, got 'abc'" in one_error_line(capsys)
    args = ["distill", ENV_ID, "--teacher", str(sb3_run), "--set", "minibatch_size=0"]
    assert main([*args, "--out", str(out)]) == 2
    assert "minibatch_size must be > 0" in one_error_line(capsys)
    assert not out.exists()


# --- 7. the mismatch message -------------------------------------------------------------------


def test_a_size_mismatch_on_the_same_env_reports_the_sizes(sb3_run, tmp_path, capsys):
    folder = copy_policy(sb3_run, tmp_path)
    info = json.loads((folder / "policy.json").read_text())
    info["env_kwargs"]["observation__lookahead_steps"] = [1, 5]
    (folder / "policy.json").write_text(json.dumps(info))
    capsys.readouterr()
    assert main(["eval", ENV_ID, "--policy", str(folder), "--episodes", "1"]) == 2
    err = one_error_line(capsys)
    want = trainers.load_policy(sb3_run).model.observation_space.shape[0]
    assert f"its network takes {want} inputs" in err and "evaluate it on" not in err
    assert "fix the env arguments in its policy.json" in err
