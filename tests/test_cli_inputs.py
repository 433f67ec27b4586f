"""Bad inputs are stopped at the door: one line on stderr, a non-zero exit, nothing written."""

from __future__ import annotations

import json
import shutil

import pytest

from mimic_cli.main import main


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err
    assert len(err.splitlines()) == 1, err
    assert err.startswith("error: ")
    return err


@pytest.mark.parametrize("steps", ["-5", "0"])
def test_train_refuses_non_positive_steps(steps, tmp_path, capsys):
    out = tmp_path / "run"
    args = ["train", "MimicGo2-Trot-v0", "--steps", steps, "--out", str(out), "--no-progress"]
    assert main(args) == 2
    assert one_error_line(capsys) == (
        f"error: --steps must be a positive number of env steps, got {steps}"
    )
    assert not out.exists()


def test_distill_refuses_non_positive_steps(tmp_path, capsys):
    args = ["distill", "MimicGo2-Trot-v0", "--teacher", str(tmp_path), "--steps", "0"]
    assert main(args) == 2
    assert "--steps must be a positive number" in one_error_line(capsys)


@pytest.mark.parametrize(
    "args, message",
    [
        (["eval", "MimicGo2-Trot-v0", "--policy", "x", "--episodes", "0"], "--episodes must be"),
        (["eval", "MimicGo2-Trot-v0", "--policy", "x", "--episodes", "-2"], "--episodes must be"),
        (["demo", "--steps", "0"], "--steps must be a positive number"),
        (["demo", "--episodes", "0"], "--episodes must be >= 1"),
    ],
)
def test_eval_and_demo_refuse_non_positive_counts(args, message, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(args) == 2
    assert message in one_error_line(capsys)
    assert not (tmp_path / "mimic_demo").exists()


def test_missing_policy_folder_is_named(tmp_path, capsys):
    missing = tmp_path / "runs" / "nothing"
    assert main(["eval", "MimicGo2-Trot-v0", "--policy", str(missing)]) == 2
    err = one_error_line(capsys)
    assert err.startswith(f"error: policy folder not found: {missing}")


def test_file_that_is_not_an_npz(tmp_path, capsys):
    bad = tmp_path / "random.npz"
    bad.write_bytes(bytes(range(256)) * 8)
    assert main(["render", str(bad), "-o", str(tmp_path / "x.mp4")]) == 2
    err = one_error_line(capsys)
    assert "not a zip archive" in err and "allow_pickle" not in err


@pytest.fixture(scope="module")
def go2_policy(tmp_path_factory):
    """A (barely) trained Go2 trot policy: the run folder of `mimic train`."""
    pytest.importorskip("stable_baselines3")
    run = tmp_path_factory.mktemp("runs") / "trot"
    sets = [
        "num_envs=1",
        'vec_env="serial"',
        "num_steps=64",
        "minibatch_size=64",
        "update_epochs=1",
    ]
    args = ["train", "MimicGo2-Trot-v0", "--steps", "64", "--out", str(run), "--no-progress"]
    assert main(args + [a for s in sets for a in ("--set", s)]) == 0
    return run


def test_policy_of_another_robot(go2_policy, capsys):
    capsys.readouterr()
    assert main(["eval", "MimicGo2W-Trot-v0", "--policy", str(go2_policy)]) == 2
    err = one_error_line(capsys)
    assert "was trained on MimicGo2-Trot-v0 (robot go2); MimicGo2W-Trot-v0 is robot go2w" in err
    assert "broadcast" not in err


def _edited_copy(policy_run, tmp_path, **env_kwargs):
    run = tmp_path / "edited"
    shutil.copytree(policy_run, run)
    info_path = run / "policy" / "policy.json"
    info = json.loads(info_path.read_text())
    info["env_kwargs"] = {**info.get("env_kwargs", {}), **env_kwargs}
    info_path.write_text(json.dumps(info))
    return run


def test_policy_of_another_observation_size(go2_policy, tmp_path, capsys):
    run = _edited_copy(go2_policy, tmp_path, observation__lookahead_steps=[1, 5])
    capsys.readouterr()
    assert main(["eval", "MimicGo2-Trot-v0", "--policy", str(run), "--episodes", "1"]) == 2
    err = one_error_line(capsys)
    assert "was trained on MimicGo2-Trot-v0 and does not take" in err
    assert "teacher observations of size" in err


def test_policy_of_another_observation_mode(go2_policy, tmp_path, capsys):
    run = _edited_copy(go2_policy, tmp_path, obs_mode="student")
    capsys.readouterr()
    assert main(["eval", "MimicGo2-Trot-v0", "--policy", str(run)]) == 2
    err = one_error_line(capsys)
    assert "acts on 'teacher' observations but was trained with obs_mode='student'" in err


def test_distill_teacher_of_another_robot(go2_policy, tmp_path, capsys):
    capsys.readouterr()
    args = ["distill", "MimicGo2W-Trot-v0", "--teacher", str(go2_policy), "--out", str(tmp_path)]
    assert main(args) == 2
    err = one_error_line(capsys)
    assert "(robot go2); MimicGo2W-Trot-v0 is robot go2w; distil it on MimicGo2-Trot-v0" in err


# --- mimic remove --------------------------------------------------------------------------

STAND = """
DURATION = 1.0
CYCLIC = True
AERIAL = False
import numpy as np
def base_position(phi):
    return (0.0, 0.0, 0.30)
def base_orientation(phi):
    return (0.0, 0.0, 0.0)
def foot_positions(phi):
    z = 0.022 - 0.30
    return np.array([[0.19, 0.142, z], [0.19, -0.142, z], [-0.19, 0.142, z], [-0.19, -0.142, z]])
"""


@pytest.fixture
def stand_reference(tmp_path, isolated_mimic_home, capsys):
    program = tmp_path / "stand.py"
    program.write_text(STAND)
    assert main(["check", str(program), "--robot", "go2", "--save", "Stand"]) == 0
    capsys.readouterr()
    return isolated_mimic_home / "references" / "go2" / "Stand.npz"


def test_remove_with_yes(stand_reference, capsys):
    assert main(["remove", "Stand", "--robot", "go2", "--yes"]) == 0
    assert f"removed {stand_reference}" in capsys.readouterr().out
    assert not stand_reference.exists()
    assert main(["remove", "Stand", "--robot", "go2", "--yes"]) == 2
    assert "no user reference 'Stand' for robot 'go2'" in one_error_line(capsys)


def test_remove_asks_first(stand_reference, capsys, monkeypatch):
    monkeypatch.setattr("sys.stdin.isatty", lambda: True)
    monkeypatch.setattr("builtins.input", lambda prompt: "n")
    assert main(["remove", "Stand", "--robot", "go2"]) == 1
    assert stand_reference.exists()
    monkeypatch.setattr("builtins.input", lambda prompt: "y")
    assert main(["remove", "Stand", "--robot", "go2"]) == 0
    assert not stand_reference.exists()


def test_remove_without_a_terminal_needs_yes(stand_reference, capsys, monkeypatch):
    monkeypatch.setattr("sys.stdin.isatty", lambda: False)
    assert main(["remove", "Stand", "--robot", "go2"]) == 2
    assert "pass --yes" in one_error_line(capsys)
    assert stand_reference.exists()


def test_builtins_cannot_be_removed(capsys):
    assert main(["remove", "Trot", "--robot", "go2", "--yes"]) == 2
    err = one_error_line(capsys)
    assert err == (
        "error: MimicGo2-Trot-v0 is a built-in reference; built-ins ship with the package and "
        "cannot be removed"
    )


def test_matching_policy_is_evaluated_with_a_video(go2_policy, tmp_path, capsys):
    pytest.importorskip("imageio")
    # 2 s episodes, recorded with the policy as training would: a 50-frame video, not 500
    run = _edited_copy(go2_policy, tmp_path, termination__episode_length_s=2.0)
    video = tmp_path / "trot.gif"
    args = ["eval", "MimicGo2-Trot-v0", "--policy", str(run), "--episodes", "1",
            "--robustness-episodes", "0", "--video", str(video), "--no-progress", "--json"]  # fmt: skip
    assert main(args) == 0
    figures = json.loads(capsys.readouterr().out)
    assert figures["episode_s"] == pytest.approx(2.0)  # eval ran the policy's recorded episode
    assert figures["video"] == str(video) and video.stat().st_size > 0
