"""`mimic export`: the ONNX file run with onnxruntime matches the torch policy on recorded
observations, policy.json describes the deployment, and the exported student runs in the sim
with numpy + onnxruntime only."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("torch")

import torch

from mimic_cli.main import main
from mimic_envs import trainers
from mimic_envs.export import export_policy
from mimic_envs.onnx_policy import OnnxPolicy
from mimic_envs.trainers.base import write_policy_info
from mimic_envs.trainers.networks import build_mlp

pytest.importorskip("onnxruntime")
ENV_ID = "MimicGo2-Custom-v0"
EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "run_onnx_policy.py"


@pytest.fixture(scope="module")
def teacher_dir(tmp_path_factory, reference_path) -> Path:
    """A barely trained sb3-ppo teacher on the sway reference (observation normalization on)."""
    sb3 = trainers.get_trainer("sb3-ppo")
    overrides = {"num_envs": 1, "vec_env": "serial", "num_steps": 256, "minibatch_size": 64,
                 "hidden_sizes": (64, 64), "checkpoint_every": 0}  # fmt: skip
    out = tmp_path_factory.mktemp("teacher")
    sb3.train(ENV_ID, sb3.make_config(ENV_ID, overrides), out, steps=512,
              env_kwargs={"reference": str(reference_path)}, progress=False)  # fmt: skip
    return out / "policy"


@pytest.fixture(scope="module")
def student_dir(tmp_path_factory, teacher_dir) -> Path:
    """A DAgger student of that teacher (student observations: 50-step history)."""
    dagger = trainers.get_trainer("dagger")
    overrides = {"num_envs": 1, "rollout_steps": 128, "beta_decay_iterations": 1, "bc_epochs": 1,
                 "minibatch_size": 64, "hidden_sizes": (32, 32), "checkpoint_every": 0,
                 "teacher": str(teacher_dir)}  # fmt: skip
    out = tmp_path_factory.mktemp("student")
    dagger.train(ENV_ID, dagger.make_config(ENV_ID, overrides), out, steps=256, progress=False)
    return out


@pytest.fixture(scope="module")
def torchrl_dir(tmp_path_factory, reference_path) -> Path:
    """A torchrl-ppo actor folder in that trainer's format, with random weights."""
    from mimic_envs.trainers.torchrl_ppo import WEIGHTS_FILE

    env = gym.make(f"mimic_envs:{ENV_ID}", reference=str(reference_path))
    obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]
    env.close()
    torch.manual_seed(0)
    net = build_mlp(obs_dim, (32, 16), 2 * act_dim)
    folder = tmp_path_factory.mktemp("torchrl") / "policy"
    folder.mkdir()
    torch.save(
        {"state_dict": net.state_dict(), "obs_dim": obs_dim, "act_dim": act_dim,
         "hidden_sizes": [32, 16], "obs_loc": torch.randn(obs_dim) * 0.1,
         "obs_scale": torch.rand(obs_dim) + 0.5, "obs_clip": 5.0,
         "action_low": -torch.ones(act_dim), "action_high": torch.ones(act_dim)},
        folder / WEIGHTS_FILE,
    )  # fmt: skip
    write_policy_info(folder, "torchrl-ppo", ENV_ID, "teacher",
                      env_kwargs={"reference": str(reference_path)})  # fmt: skip
    return folder


def recorded_observations(policy_dir: Path, steps: int = 60) -> np.ndarray:
    """Observations of an episode driven by the torch policy plus action noise."""
    info = trainers.read_policy_info(policy_dir)
    policy = trainers.load_policy(policy_dir)
    kwargs = {**info["env_kwargs"], "obs_mode": info["obs_mode"], "randomize": True}
    env = gym.make(f"mimic_envs:{ENV_ID}", **kwargs)
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    out = [obs]
    for _ in range(steps):
        a = np.clip(policy.act(obs) + rng.normal(0, 0.3, env.action_space.shape), -1, 1)
        obs, _, term, trunc, _ = env.step(a)
        out.append(obs)
        if term or trunc:
            obs, _ = env.reset()
    env.close()
    rows = np.array(out, dtype=np.float32)
    return np.concatenate([rows, rows[:5] * 50.0])  # and some far outside the normalizer


@pytest.mark.parametrize("which", ["student_dir", "teacher_dir", "torchrl_dir"])
def test_onnx_matches_the_torch_policy(which, request, tmp_path):
    policy_dir = request.getfixturevalue(which)
    result = export_policy(policy_dir, tmp_path / "policy.onnx")
    torch_policy = trainers.load_policy(policy_dir)
    onnx_policy = OnnxPolicy(result.model_path)
    obs = recorded_observations(policy_dir)
    expected = np.asarray(torch_policy.act(obs), dtype=np.float32)
    got = onnx_policy.act(obs)
    assert got.shape == expected.shape == (len(obs), result.act_dim)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-5)
    np.testing.assert_allclose(onnx_policy.act(obs[3]), expected[3], rtol=0, atol=1e-5)
    assert np.abs(got).max() <= 1.0


def test_an_onnx_policy_pickles_and_its_copy_runs_the_same_model(student_dir, tmp_path):
    """A copy (a process pool's worker gets one by pickle) runs the model it was made from,
    even once the file is gone."""
    import copy
    import pickle

    result = export_policy(student_dir, tmp_path / "policy.onnx")
    policy = OnnxPolicy(result.model_path)
    obs = recorded_observations(student_dir, steps=8)
    expected = policy.act(obs)
    result.model_path.unlink()
    for twin in (pickle.loads(pickle.dumps(policy)), copy.deepcopy(policy)):
        np.testing.assert_array_equal(twin.act(obs), expected)
        assert (twin.env_id, twin.obs_mode, twin.obs_dim) == (
            policy.env_id, policy.obs_mode, policy.obs_dim)  # fmt: skip
    np.testing.assert_array_equal(policy.act(obs), expected)  # the original is untouched


def test_policy_json_describes_the_deployment(student_dir, tmp_path):
    result = export_policy(student_dir, tmp_path / "student.onnx")
    d = json.loads(result.description_path.read_text())
    assert d["robot"] == "go2" and d["obs_mode"] == "student" and d["trainer"] == "dagger"
    assert d["joint_order"][:3] == ["FL_hip_joint", "FL_thigh_joint", "FL_calf_joint"]
    assert len(d["joint_order"]) == d["action"]["size"] == result.act_dim == 12
    legs = d["action"]["legs"]
    assert len(legs["offset"]) == len(legs["scale"]) == 12 and legs["unit"] == "rad"
    assert d["control"]["rate_hz"] == pytest.approx(50.0)
    assert d["control"]["physics_steps_per_control_step"] == 5
    assert d["pd_gains"]["legs"]["kp"] == [40.0] * 12
    obs = d["observation"]
    assert obs["size"] == result.obs_dim
    stops = [c["stop"] for c in obs["channels"]]
    assert [c["start"] for c in obs["channels"]] == [0, *stops[:-1]] and stops[-1] == obs["size"]
    assert all(c["unit"] for c in obs["channels"])
    history = obs["history"]
    assert history["length"] == 50
    assert history["length"] * history["frame_size"] == next(
        c["size"] for c in obs["channels"] if c["name"] == "history"
    )
    assert d["input"]["normalization"].startswith("inside the model")


def test_cli_writes_both_files_and_refuses_to_overwrite(student_dir, tmp_path, capsys):
    out = tmp_path / "exported" / "policy.onnx"
    assert main(["export", str(student_dir), "--format", "onnx", "-o", str(out)]) == 0
    assert out.is_file() and (out.parent / "policy.json").is_file()
    assert main(["export", str(student_dir), "-o", str(out)]) == 2
    assert "exists" in capsys.readouterr().err
    assert main(["export", str(student_dir), "-o", str(out), "--overwrite"]) == 0
    assert main(["export", str(tmp_path / "nothing"), "-o", str(tmp_path / "x.onnx")]) == 2


def test_exported_student_runs_in_the_sim_without_torch(student_dir, tmp_path):
    result = export_policy(student_dir, tmp_path / "policy.onnx")
    proc = subprocess.run(
        [sys.executable, str(EXAMPLE), str(result.model_path), "--episodes", "1",
         "--robustness-episodes", "0", "--json", str(tmp_path / "figures.json")],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    figures = json.loads((tmp_path / "figures.json").read_text())
    assert figures["torch_imported"] is False
    assert figures["E_RP"] >= 0 and figures["E_JR"] >= 0
    assert "E_* over " in proc.stdout  # what the printed figures cover, as in mimic eval


def test_two_exports_in_one_folder_keep_a_description_each(student_dir, teacher_dir, tmp_path):
    first = export_policy(student_dir, tmp_path / "student.onnx")
    second = export_policy(teacher_dir, tmp_path / "teacher.onnx")
    assert first.description_path.name == "policy.json"
    assert second.description_path.name == "teacher.json"  # policy.json is the student's
    for result in (first, second):
        policy = OnnxPolicy(result.model_path)
        assert policy.description["model_file"] == result.model_path.name
        assert policy.obs_dim == result.obs_dim
        policy.act(np.zeros(result.obs_dim, dtype=np.float32))
    with pytest.raises(ValueError, match="policy takes"):
        OnnxPolicy(second.model_path).act(np.zeros(first.obs_dim, dtype=np.float32))
    with pytest.raises(ValueError, match="they come from different exports"):
        OnnxPolicy(second.model_path, description=first.description_path)
    # policy.json beside a model it does not describe (another model of the folder)
    (tmp_path / "teacher.json").rename(tmp_path / "elsewhere.json")
    with pytest.raises(ValueError, match=r"describes student\.onnx, not teacher\.onnx"):
        OnnxPolicy(second.model_path)
    (tmp_path / "elsewhere.json").rename(tmp_path / "teacher.json")
    # a copy of a model reads the description of the original
    copy = tmp_path / "student_copy.onnx"
    copy.write_bytes(first.model_path.read_bytes())
    assert OnnxPolicy(copy).obs_dim == first.obs_dim
    # --overwrite of the teacher replaces its own description, never the student's
    again = export_policy(teacher_dir, tmp_path / "teacher.onnx", overwrite=True)
    assert again.description_path == second.description_path
    assert OnnxPolicy(first.model_path).description["model_file"] == "student.onnx"
    with pytest.raises(FileExistsError, match=r"describes student\.onnx"):
        export_policy(teacher_dir, tmp_path / "other.onnx", description=first.description_path)
