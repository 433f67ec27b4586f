"""``mimic eval`` on the recorded env arguments of a run: the same figures as
``evaluate_policy`` from Python, nominal episodes that are nominal, and any recorded key."""

from __future__ import annotations

import json
import shutil

import pytest

from mimic_cli.main import main
from mimic_envs.evaluation import TRACKING_KEYS, evaluate_policy


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory):
    """A (barely) trained Go2 trot policy whose record says it was trained randomized, from
    phase 0, with the reference feedforward (the keys that broke ``mimic eval``)."""
    pytest.importorskip("stable_baselines3")
    run = tmp_path_factory.mktemp("runs") / "trot"
    sets = ["num_envs=1", 'vec_env="serial"', "num_steps=64", "minibatch_size=64",
            "update_epochs=1"]  # fmt: skip
    args = ["train", "MimicGo2-Trot-v0", "--steps", "64", "--out", str(run), "--no-progress"]
    assert main(args + [a for s in sets for a in ("--set", s)]) == 0
    edited = run.parent / "recorded"
    shutil.copytree(run, edited)
    info_path = edited / "policy" / "policy.json"
    info = json.loads(info_path.read_text())
    info["env_kwargs"] = {
        **info.get("env_kwargs", {}),
        "randomization__enabled": True,
        "reference__init_phase": "zero",
        "control__reference_feedforward": True,
    }
    info_path.write_text(json.dumps(info))
    return edited


def _eval(run, seed: int, capsys) -> dict:
    capsys.readouterr()
    args = ["eval", "MimicGo2-Trot-v0", "--policy", str(run), "--episodes", "3",
            "--robustness-episodes", "0", "--seed", str(seed), "--json"]  # fmt: skip
    assert main(args) == 0
    return json.loads(capsys.readouterr().out)


def test_eval_of_a_run_with_recorded_env_kwargs(trained_run, capsys):
    from mimic_envs.trainers import load_policy

    a, b = _eval(trained_run, 0, capsys), _eval(trained_run, 7, capsys)
    for key in TRACKING_KEYS:  # nominal: no seed-dependent randomization
        assert a[key] == b[key], key
    assert a["nominal_deterministic"] is True and a["episodes"] == 1
    assert a["episodes_requested"] == 3
    python = evaluate_policy(
        "MimicGo2-Trot-v0", load_policy(trained_run), episodes=3, robustness_episodes=0
    )
    for key in TRACKING_KEYS:  # the CLI and Python merge the recorded arguments alike
        assert python[key] == pytest.approx(a[key], rel=1e-12), key


def test_the_text_report_says_when_nominal_episodes_repeat(trained_run, capsys):
    capsys.readouterr()
    args = ["eval", "MimicGo2-Trot-v0", "--policy", str(trained_run), "--episodes", "2",
            "--robustness-episodes", "0"]  # fmt: skip
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "nominal episodes are deterministic: 1 distinct rollout (2 requested" in out


def test_eval_warns_when_the_env_tracks_another_reference_than_the_policy_did(
    trained_run, tmp_path, capsys
):
    """A user reference saved under a built-in's name (or another file) makes the same id
    another motion: the recorded fingerprint says so."""
    from mimic_envs.envs.reference_record import reference_of, reference_record

    run = tmp_path / "run"
    shutil.copytree(trained_run, run)
    info_path = run / "policy" / "policy.json"
    info = json.loads(info_path.read_text())
    # the trainer recorded the reference it trained on
    assert info["reference"]["fingerprint"] == reference_of("MimicGo2-Trot-v0").fingerprint
    bound = reference_record("MimicGo2-Bound-v0")
    for recorded, warned in ((reference_record("MimicGo2-Trot-v0"), False), (bound, True)):
        info["reference"] = recorded
        info_path.write_text(json.dumps(info))
        capsys.readouterr()
        args = ["eval", "MimicGo2-Trot-v0", "--policy", str(run), "--episodes", "1",
                "--robustness-episodes", "0", "--json"]  # fmt: skip
        assert main(args) == 0
        err = capsys.readouterr().err
        assert ("trained on reference go2 Bound" in err) is warned, err
