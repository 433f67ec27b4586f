"""Mistyped names get a did-you-mean, unknown flags the subcommand's usage line, and
``check --json`` usage errors their JSON."""

from __future__ import annotations

import json

import pytest

from mimic_cli.arguments import close_matches, did_you_mean, env_id_suggestions
from mimic_cli.main import UsageExit, main

KNOWN = ["MimicGo2-Trot-v0", "MimicGo2W-Trot-v0", "MimicGo2-Bound-v0", "MimicGo2W-FrontFlip-v0"]


def test_close_matches_put_a_case_twin_first():
    assert close_matches("trot", ["Trot", "DemoTrot", "Bound"]) == ["Trot"]
    assert close_matches("Trott", ["Trot", "Bound"]) == ["Trot"]
    assert close_matches("zzz", ["Trot"]) == []
    assert did_you_mean("sb3ppo", ["dagger", "sb3-ppo", "torchrl-ppo"]) == "did you mean sb3-ppo?"
    assert did_you_mean("zzz", ["Trot"]) == ""


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("Trot", ["MimicGo2-Trot-v0", "MimicGo2W-Trot-v0"]),
        ("frontflip", ["MimicGo2W-FrontFlip-v0"]),
        ("MimicGo2-Bund-v0", ["MimicGo2-Bound-v0"]),
        ("Frontflp", ["MimicGo2W-FrontFlip-v0"]),
    ],
)
def test_env_id_suggestions(text, expected):
    assert env_id_suggestions(text, KNOWN) == expected


def _usage_error(argv: list[str], capsys) -> str:
    with pytest.raises(UsageExit) as caught:
        main(argv)
    assert caught.value.code == 2
    return capsys.readouterr().err


def test_an_unknown_subcommand_names_the_close_one(capsys):
    err = _usage_error(["trian"], capsys)
    assert "invalid choice: 'trian'; did you mean train?" in err


def test_an_unknown_flag_shows_the_subcommands_usage(capsys):
    err = _usage_error(["list", "--jsn"], capsys)
    assert err.startswith("usage: mimic list ")
    assert "mimic list: error: unrecognized arguments: --jsn; did you mean --json?" in err


def test_an_invalid_choice_names_the_close_one(capsys):
    err = _usage_error(["generate", "x", "--backend", "ofline"], capsys)
    assert "invalid choice: 'ofline'; did you mean offline?" in err


def _error_line(argv: list[str], capsys) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def test_a_skill_name_as_env_id_names_its_env_ids(capsys):
    line = _error_line(["train", "Trot"], capsys)
    assert "unknown env id 'Trot'; did you mean MimicGo2-Trot-v0 or MimicGo2W-Trot-v0?" in line


def test_a_mistyped_trainer_names_the_installed_one(capsys):
    line = _error_line(["train", "MimicGo2-Trot-v0", "--trainer", "sb3ppo"], capsys)
    assert line.startswith("error: unknown trainer 'sb3ppo'") and "did you mean sb3-ppo?" in line


def test_a_mistyped_set_key_names_the_close_one(capsys):
    pytest.importorskip("stable_baselines3")
    line = _error_line(["train", "MimicGo2-Trot-v0", "--set", "num_env=4"], capsys)
    assert "config key 'num_env'" in line and line.endswith("did you mean 'num_envs'?")


@pytest.mark.parametrize(
    ("skill", "hint"),
    [("trot", "names are case-sensitive: did you mean Trot?"), ("Trott", "did you mean Trot?")],
)
def test_a_skill_in_the_wrong_case_names_the_right_one(tmp_path, capsys, skill, hint):
    out = str(tmp_path / "a.gif")
    line = _error_line(["render", skill, "--robot", "go2", "-o", out], capsys)
    assert line == f"error: no reference {skill!r} for robot 'go2'; {hint}"
    assert "did you mean Trot?" in _error_line(["render", skill, "-o", out], capsys)


# ---------------------------------------------------------------------- check --json


def test_check_json_usage_errors_print_json(tmp_path, capsys):
    missing = str(tmp_path / "missing.py")
    assert main(["check", missing, "--json"]) == 2
    out, err = capsys.readouterr()
    report = json.loads(out)
    assert report["passed"] is False and report["error"]["kind"] == "usage"
    assert missing in report["error"]["message"] and err.startswith("error: ")


def test_check_json_parse_errors_print_json(tmp_path, capsys):
    with pytest.raises(UsageExit):
        main(["check", "x.py", "--json", "--aerial", "maybe"])
    out, err = capsys.readouterr()
    assert "invalid choice: 'maybe'" in json.loads(out)["error"]["message"]
    assert "usage: mimic check" in err
