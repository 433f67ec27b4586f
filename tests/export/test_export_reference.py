"""`mimic export` records the reference the policy was trained on (the training record and the
file itself beside the model); `OnnxPolicy`, `evaluate_policy`, `python -m mimic_envs.onnx_run`
and `mimic eval` (which runs an export too) say in one line when the env tracks another
motion; an env the runner cannot make is one error line; the graph's output stays in [-1, 1]
for NaN and infinite observations; the description says how to build the goal block."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("torch")


from mimic_cli.main import main as mimic
from mimic_envs import references
from mimic_envs.evaluation import evaluate_policy
from mimic_envs.export import export_policy
from mimic_envs.goal_observation import GOAL_CHANNELS, GoalObservation
from mimic_envs.onnx_policy import OnnxPolicy
from mimic_envs.onnx_run import main as onnx_run
from mimic_envs.references.npz_file import read_npz
from tests.policy_folders import random_student_folder

pytest.importorskip("onnx")
pytest.importorskip("onnxruntime")
ENV_ID = "MimicGo2W-Trot-v0"
OTHER = "CrabDiagonalScuttle"
ONE = ["--episodes", "1", "--robustness-episodes", "0"]


def tiny_policy(folder: Path, obs_mode: str = "student") -> Path:
    """A dagger-format policy folder for ``ENV_ID`` with random weights (its policy.json
    records the built-in Trot as the training reference)."""
    return random_student_folder(folder, ENV_ID, obs_mode)


@pytest.fixture(scope="module")
def export(tmp_path_factory) -> Path:
    """An export of a tiny Go2-W Trot student: exp/student.onnx, its policy.json, its
    reference file."""
    root = tmp_path_factory.mktemp("student")
    return export_policy(tiny_policy(root / "policy"), root / "exp" / "student.onnx").model_path


def shadow_trot() -> None:
    """Save another motion under the built-in Trot's name (in this test's MIMIC_HOME)."""
    references.save(references.load("go2w", OTHER), skill="Trot", overwrite=True)


def test_export_records_the_training_reference_and_writes_it(export):
    d = json.loads(export.with_name("policy.json").read_text())
    training = json.loads((export.parents[1] / "policy" / "policy.json").read_text())
    assert d["reference"] == training["reference"]
    ref_file = export.with_name("student.reference.npz")
    assert d["reference_file"]["file"] == ref_file.name == d["goal"]["reference_file"]
    written = read_npz(ref_file)
    assert written.fingerprint == training["reference"]["fingerprint"]
    assert d["reference_file"]["fingerprint"] == written.fingerprint
    assert "map joints by name" in d["joint_order_note"]
    last = next(c for c in d["observation"]["channels"] if c["name"] == "proprio/last_action")
    assert "zero action at an episode's first step" in last["meaning"]


def test_the_reference_file_is_refused_and_overwritten_like_the_model(tmp_path):
    folder = tiny_policy(tmp_path / "policy")
    out = tmp_path / "exp" / "student.onnx"
    out.parent.mkdir()
    ref_file = out.with_name("student.reference.npz")
    ref_file.write_bytes(b"mine")
    with pytest.raises(FileExistsError, match=r"student\.reference\.npz exists; pass --overwrite"):
        export_policy(folder, out)
    assert ref_file.read_bytes() == b"mine" and not out.exists()
    export_policy(folder, out, overwrite=True)
    assert read_npz(ref_file).skill == "Trot"


def test_export_after_a_shadowing_save_writes_the_training_motion(tmp_path):
    folder = tiny_policy(tmp_path / "policy")
    trained = json.loads((folder / "policy.json").read_text())["reference"]["fingerprint"]
    shadow_trot()
    result = export_policy(folder, tmp_path / "exp" / "student.onnx")
    assert read_npz(result.reference_path).fingerprint == trained


def test_goal_block_from_the_description_alone_equals_the_env(export):
    goal = GoalObservation.from_description(export.with_name("policy.json"))
    env = gym.make(f"mimic_envs:{ENV_ID}", obs_mode="student", reference__init_phase="zero")
    u = env.unwrapped
    d = json.loads(export.with_name("policy.json").read_text())
    block = slice(d["goal"]["start"], d["goal"]["stop"])
    assert d["goal"]["channels"] == list(GOAL_CHANNELS) and block.stop - block.start == 52
    legs = [int(u.model.joint(n).qposadr[0]) for n in d["joint_order"][:12]]
    obs, _ = env.reset(seed=0)
    for t in range(40):
        np.testing.assert_array_equal(goal(t, u.data.qpos[legs]).astype(np.float32), obs[block])
        obs, _, term, trunc, _ = env.step(np.zeros(16))
        assert not (term or trunc)
    env.close()


def test_onnx_users_are_told_of_another_reference(export, capsys):
    policy = OnnxPolicy(export)
    env = gym.make(f"mimic_envs:{ENV_ID}", **policy.env_kwargs)
    assert policy.reference_change(env) is None
    env.close()
    shadow_trot()
    env = gym.make(f"mimic_envs:{ENV_ID}", **policy.env_kwargs)
    change = policy.reference_change(env)
    env.close()
    assert change and "\n" not in change and OTHER not in change  # the file is Trot.npz
    with pytest.warns(UserWarning, match="the policy was trained on reference go2w Trot"):
        evaluate_policy(ENV_ID, policy, episodes=1, robustness_episodes=0)
    assert onnx_run([str(export), *ONE]) == 1  # it ran; 1: this test process imported torch
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"warning: {export}: the policy was trained on")


def test_onnx_run_says_in_one_line_that_the_env_cannot_be_made(export, tmp_path, capsys):
    for name in ("student.onnx", "student.reference.npz"):
        (tmp_path / name).write_bytes(export.with_name(name).read_bytes())
    d = json.loads(export.with_name("policy.json").read_text())
    (tmp_path / "policy.json").write_text(json.dumps({**d, "env_id": "MimicGo2W-Nope-v0"}))
    assert onnx_run([str(tmp_path / "student.onnx"), *ONE]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ")
    assert "'MimicGo2W-Nope-v0', which is not registered" in err[0]


@pytest.mark.parametrize("which", ["model", "folder"])
def test_mimic_eval_runs_an_export(export, which, capsys):
    target = export if which == "model" else export.parent
    assert mimic(["eval", ENV_ID, "--policy", str(target), *ONE, "--json"]) == 0
    figures = json.loads(capsys.readouterr().out)
    assert figures["trainer"] == "dagger" and figures["episodes"] == 1


def test_mimic_eval_of_an_export_warns_once_of_another_reference(export, capsys):
    shadow_trot()
    assert mimic(["eval", ENV_ID, "--policy", str(export), *ONE, "--json"]) == 0
    err = [x for x in capsys.readouterr().err.splitlines() if "trained on reference" in x]
    assert len(err) == 1 and err[0].startswith(f"warning: {export}: ")


def test_non_finite_observations_give_actions_in_range(export):
    policy = OnnxPolicy(export)
    size = policy.obs_dim
    nan = policy.act(np.full(size, np.nan, np.float32))
    np.testing.assert_array_equal(nan, np.zeros(16, np.float32))  # a NaN action is 0 in the env
    for bad in (np.inf, -np.inf):
        a = policy.act(np.full(size, bad, np.float32))
        assert np.isfinite(a).all() and np.abs(a).max() <= 1.0
    mixed = np.zeros((3, size), np.float32)
    mixed[1, 7] = np.nan
    out = policy.act(mixed)
    assert np.isfinite(out).all() and np.abs(out).max() <= 1.0


def test_a_teacher_export_has_no_goal_record_but_its_reference(tmp_path):
    folder = tiny_policy(tmp_path / "policy", obs_mode="teacher")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the teacher warning
        result = export_policy(folder, tmp_path / "exp" / "teacher.onnx")
    d = json.loads(result.description_path.read_text())
    assert "goal" not in d and d["reference_file"]["file"] == "teacher.reference.npz"
    with pytest.raises(ValueError, match="has no 'goal' record"):
        GoalObservation.from_description(result.description_path)


def test_a_description_in_another_folder_names_the_files_relative_to_it(tmp_path):
    folder = tiny_policy(tmp_path / "policy")
    desc = tmp_path / "B" / "desc.json"
    result = export_policy(folder, tmp_path / "A" / "student.onnx", description=desc)
    d = json.loads(desc.read_text())
    assert d["model_file"] == "../A/student.onnx"
    assert (
        d["reference_file"]["file"] == "../A/student.reference.npz" == d["goal"]["reference_file"]
    )
    goal = GoalObservation.from_description(desc)
    assert goal.reference.fingerprint == read_npz(result.reference_path).fingerprint
    assert OnnxPolicy(result.model_path, description=desc).obs_dim == d["input"]["shape"][-1]
    assert mimic(["eval", ENV_ID, "--policy", str(desc), *ONE]) == 0  # finds ../A/student.onnx
    # a description beside the model still names them by name alone
    beside = export_policy(folder, tmp_path / "C" / "student.onnx")
    d = json.loads(beside.description_path.read_text())
    assert d["model_file"] == "student.onnx"
    assert d["goal"]["reference_file"] == "student.reference.npz"


def test_another_reference_of_the_same_length_is_refused_unless_asked(export, tmp_path):
    desc = export.with_name("policy.json")
    renamed = read_npz(export.with_name("student.reference.npz")).with_meta(skill="TrotCopy")
    other = tmp_path / "copy.npz"
    references.write_npz_atomic(renamed, other)
    with pytest.raises(ValueError, match=r"copy\.npz is reference [0-9a-f]{16}, .* records "):
        GoalObservation.from_description(desc, reference=other)
    goal = GoalObservation.from_description(desc, reference=other, check_fingerprint=False)
    assert goal.reference.skill == "TrotCopy"


def recorded_trot(folder: Path, **changes) -> None:
    """Make ``folder``'s policy.json record the Trot with ``changes`` (a fingerprint that no
    file holds: the recorded file no longer holds the training motion)."""
    info_path = folder / "policy.json"
    info = json.loads(info_path.read_text())
    info["reference"] = {**info["reference"], "fingerprint": "0123456789abcdef", **changes}
    info_path.write_text(json.dumps(info))


@pytest.mark.parametrize("rebuilt", [True, False])
def test_export_says_when_it_writes_the_envs_reference(tmp_path, capsys, rebuilt):
    folder = tiny_policy(tmp_path / "policy")
    recorded_trot(folder, **({} if rebuilt else {"file": str(tmp_path / "gone.npz")}))
    out = tmp_path / "exp" / "student.onnx"
    assert mimic(["export", str(folder), "-o", str(out)]) == 0
    captured = capsys.readouterr()
    err = [x for x in captured.err.splitlines() if "trained on reference" in x]
    assert len(err) == 1 and "figures" not in err[0], err
    if rebuilt:
        assert "that file has changed since training (fingerprint 0123456789abcdef -> " in err[0]
        assert "a motion the policy did not train on, however close" in err[0]
    else:
        assert "another motion; that file no longer holds it" in err[0]
        assert "a motion the policy never saw" in err[0]
    assert "the env's reference (NOT the one it was trained on)" in captured.out
    assert read_npz(out.with_name("student.reference.npz")).skill == "Trot"
    with pytest.warns(UserWarning, match="trained on reference go2w Trot 0123456789abcdef"):
        result = export_policy(folder, out, overwrite=True)
    assert result.reference_is_training is False


def test_the_export_of_the_training_reference_says_so(tmp_path, capsys):
    folder = tiny_policy(tmp_path / "policy")
    assert mimic(["export", str(folder), "-o", str(tmp_path / "exp" / "student.onnx")]) == 0
    assert "and the reference it was trained on, " in capsys.readouterr().out


def test_a_rebuilt_reference_file_is_told_apart_from_another_motion():
    from mimic_envs.envs.reference_record import reference_change, reference_record

    trot = references.load("go2w", "Trot")
    record = reference_record(f"mimic_envs:{ENV_ID}")
    assert reference_change(record, trot) is None
    rebuilt = reference_change({**record, "fingerprint": "0123456789abcdef"}, trot)
    assert rebuilt and "\n" not in rebuilt
    assert (
        f"that file has changed since training (fingerprint 0123456789abcdef -> {trot.fingerprint})"
        in rebuilt
    )
    assert rebuilt.endswith("a motion it did not train on, however close")
    other = reference_change(reference_record("mimic_envs:MimicGo2W-FrontFlip-v0"), trot)
    assert other and "another motion" in other and other.endswith("a motion it never saw")


def test_onnx_run_takes_the_export_folder(export, capsys):
    assert onnx_run([str(export.parent), *ONE]) == 1  # it ran; 1: this process has torch
    assert "E_RP" in capsys.readouterr().out


@pytest.mark.parametrize("what", ["missing", "empty folder"])
def test_onnx_run_refuses_what_is_no_export_in_one_line(what, tmp_path, capsys):
    path = tmp_path / "nope.onnx"
    if what == "empty folder":
        path = tmp_path
    assert onnx_run([str(path), *ONE]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "mimic export" in err[0]


def test_a_record_that_does_not_describe_the_network_is_refused(tmp_path):
    """A policy.json naming another obs_mode than the network's inputs used to export a file
    that no runtime could load (exit 0)."""
    folder = tiny_policy(tmp_path / "policy")  # a student network
    record = json.loads((folder / "policy.json").read_text())
    (folder / "policy.json").write_text(json.dumps({**record, "obs_mode": "teacher"}))
    with pytest.raises(ValueError, match=r"takes \d+ inputs but MimicGo2W-Trot-v0 observes"):
        export_policy(folder, tmp_path / "exp" / "p.onnx")
    assert not (tmp_path / "exp" / "p.onnx").exists()
