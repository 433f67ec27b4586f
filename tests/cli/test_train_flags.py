"""`mimic train` / `mimic distill`: --randomize that contradicts an --env-arg is refused, and
the help states the defaults."""

from __future__ import annotations

import dataclasses
import json

import pytest
from recording_trainer import record_trainer_calls

from mimic_cli.main import build_parser, main
from mimic_envs import trainers
from mimic_envs.trainers.base import POLICY_FILE


@pytest.fixture
def recorded(monkeypatch) -> list[dict]:
    return record_trainer_calls(monkeypatch)


@pytest.fixture
def teacher(tmp_path) -> str:
    folder = tmp_path / "teacher" / "policy"
    folder.mkdir(parents=True)
    record = {"trainer": "sb3-ppo", "env_id": "MimicGo2-Trot-v0", "obs_mode": "teacher"}
    (folder / POLICY_FILE).write_text(json.dumps(record))
    return str(folder.parent)


@pytest.mark.parametrize("command", ["train", "distill"])
@pytest.mark.parametrize(
    ("flag", "env_arg"),
    [
        ("--randomize", "randomize=false"),
        ("--no-randomize", "randomize=true"),
        ("--randomize", "randomization__enabled=false"),
    ],
)
def test_a_contradicting_randomize_is_refused(
    recorded, tmp_path, teacher, capsys, command, flag, env_arg
):
    argv = [command, "MimicGo2-Trot-v0", "--out", str(tmp_path / "run"), "--no-progress"]
    if command == "distill":
        argv += ["--teacher", teacher]
    assert main([*argv, "--env-arg", env_arg, flag]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and flag in err[0] and env_arg.split("=")[0] in err[0]
    assert recorded == []


def test_an_agreeing_flag_or_no_flag_leaves_the_env_arg(recorded, tmp_path, capsys):
    argv = ["train", "MimicGo2-Trot-v0", "--out", str(tmp_path / "run"), "--no-progress"]
    assert main([*argv, "--env-arg", "randomize=false", "--no-randomize"]) == 0
    assert recorded[-1]["randomize"] is False
    assert main([*argv, "--env-arg", "randomize=false"]) == 0
    assert recorded[-1]["randomize"] is False
    assert main(argv) == 0
    assert recorded[-1]["randomize"] is True


@pytest.mark.parametrize("key", ["autoreset_mode", "num_envs"])
def test_an_env_arg_the_trainer_sets_is_refused(recorded, tmp_path, capsys, key):
    argv = ["train", "MimicGo2-Trot-v0", "--out", str(tmp_path / "run"), "--no-progress"]
    assert main([*argv, "--env-arg", f"{key}=NextStep"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"--env-arg {key}= is the trainer's to set" in err[0]
    assert recorded == []


def _help(command: str) -> dict[str, str]:
    """``--option`` -> its help text, of one subcommand."""
    parser, _ = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command").choices[command]
    return {s: a.help or "" for a in sub._actions for s in a.option_strings}


@pytest.mark.parametrize(
    ("command", "option", "default"),
    [
        ("propose", "--backend", "anthropic (default"),
        ("eureka", "--backend", "anthropic (default"),
        ("generate", "--backend", "anthropic (default"),
        ("propose", "--mode", "harness (default"),
        ("eureka", "--out", "default runs/eureka"),
        ("demo", "--robot", "(default go2"),
        ("demo", "--seed", "(default 0)"),
        ("demo", "--episodes", "(default "),
        ("distill", "--set", "dagger config"),
        ("distill", "--env-arg", "env constructor"),
        ("distill", "--no-progress", "no progress"),
    ],
)
def test_the_help_states_what_each_option_does(command, option, default):
    assert default in _help(command)[option]


def test_the_steps_help_gives_each_trainer_default():
    text = _help("train")["--steps"]
    for name in ("sb3-ppo", "torchrl-ppo", "dagger"):
        cls = trainers.get_trainer(name).config_class
        total = next(f.default for f in dataclasses.fields(cls) if f.name == "total_steps")
        assert str(total) in text and name in text
    cls = trainers.get_trainer("dagger").config_class
    total = next(f.default for f in dataclasses.fields(cls) if f.name == "total_steps")
    assert f"default {total}" in _help("distill")["--steps"]


def test_distill_warns_when_the_teacher_learnt_another_reference(recorded, tmp_path, capsys):
    from mimic_envs.envs.reference_record import reference_record

    folder = tmp_path / "teacher" / "policy"
    folder.mkdir(parents=True)
    record = {"trainer": "sb3-ppo", "env_id": "MimicGo2-Trot-v0", "obs_mode": "teacher"}
    argv = ["distill", "MimicGo2-Trot-v0", "--teacher", str(folder.parent), "--out",
            str(tmp_path / "run"), "--no-progress"]  # fmt: skip
    for skill, warned in (("Trot", False), ("Bound", True)):
        record["reference"] = reference_record(f"MimicGo2-{skill}-v0")
        (folder / POLICY_FILE).write_text(json.dumps(record))
        assert main([*argv, "--overwrite"]) == 0
        err = capsys.readouterr().err
        assert ("trained on reference go2 Bound" in err) is warned, err


def test_distill_names_its_default_folder_by_a_config_runs_seed(tmp_path, monkeypatch):
    from pathlib import Path

    from mimic_cli.commands import train

    seen = {}
    monkeypatch.setattr(train, "run", lambda args: seen.update(out=args.out, seed=args.seed) or 0)
    record = tmp_path / "config.json"
    record.write_text(json.dumps({"trainer": "dagger", "config": {}, "seed": 7}))
    argv = ["distill", "MimicGo2-Trot-v0", "--teacher", str(tmp_path), "--config", str(record)]
    assert main(argv) == 0
    assert seen == {"out": Path("runs/MimicGo2-Trot-v0-student-s7"), "seed": None}
    assert main([*argv, "--seed", "3"]) == 0
    assert seen["out"] == Path("runs/MimicGo2-Trot-v0-student-s3")


def test_max_episode_steps_as_an_env_arg_names_the_episode_length(recorded, tmp_path, capsys):
    argv = ["train", "MimicGo2-Trot-v0", "--out", str(tmp_path / "run"), "--no-progress"]
    assert main([*argv, "--env-arg", "max_episode_steps=300"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "termination__episode_length_s=S" in err[0]
    assert recorded == []
