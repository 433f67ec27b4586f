"""Path flags: ``~`` expanded everywhere, printed commands shell-quoted, and output paths
checked before the work (one line naming the flag)."""

from __future__ import annotations

import argparse
import json
import os
import shlex
from pathlib import Path

import pytest
from recording_trainer import record_trainer_calls

from mimic_cli.arguments import user_path
from mimic_cli.main import build_parser, main, subcommand_parser
from mimic_envs import output_paths

OTHERS: set[str] = set()
"""Commands whose modules are edited elsewhere (their path flags: the same ``user_path``)."""


@pytest.fixture
def home(tmp_path, monkeypatch) -> Path:
    """A home folder for ``~``."""
    folder = tmp_path / "home"
    folder.mkdir()
    monkeypatch.setenv("HOME", str(folder))
    return folder


def test_user_path_expands_the_home_folder(home):
    assert user_path("~/tilde run") == home / "tilde run"
    assert user_path("runs/x") == Path("runs/x")


def test_every_path_flag_expands_the_home_folder():
    parser, table = build_parser()
    plain = []
    for name in table:
        sub = subcommand_parser(parser, name)
        for action in sub._actions:
            if action.type is Path and name not in OTHERS:
                plain.append(f"mimic {name} {'/'.join(action.option_strings) or action.dest}")
    assert plain == []


def test_train_out_with_a_tilde_goes_home_and_the_eval_line_is_quoted(
    home, monkeypatch, tmp_path, capsys
):
    record_trainer_calls(monkeypatch)
    monkeypatch.chdir(tmp_path)
    assert main(["train", "MimicGo2-Trot-v0", "--out=~/tilde run", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert not (tmp_path / "~").exists()
    policy = home / "tilde run" / "policy"
    assert f"evaluate: mimic eval MimicGo2-Trot-v0 --policy {shlex.quote(str(policy))}" in out


def test_the_autosave_resume_line_is_quoted(tmp_path):
    from mimic_cli.commands.keyframe import check_autosave

    taken = tmp_path / "my session.json"
    taken.write_text("{}")
    with pytest.raises(ValueError) as caught:
        check_autosave(taken, None)
    quoted = shlex.quote(str(taken))
    assert f"`mimic keyframe {quoted} --autosave {quoted}`" in str(caught.value)


# --------------------------------------------------------------- output paths, checked first


def test_output_file_checks(tmp_path, monkeypatch):
    afile = tmp_path / "afile"
    afile.write_text("x")
    with pytest.raises(NotADirectoryError, match=r"^-o .*afile/v.gif: .*afile is a file"):
        output_paths.check_output_file(afile / "v.gif", "-o")
    with pytest.raises(IsADirectoryError, match=r"^-o .* is a folder"):
        output_paths.check_output_file(tmp_path, "-o")
    with pytest.raises(FileExistsError, match="pass --overwrite"):
        output_paths.check_output_file(afile, "--out", overwrite=False)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        output_paths.check_output_file(tmp_path / "new" / "v.gif", "-o")
    assert output_paths.check_output_file(tmp_path / "new" / "v.gif", "-o", make_parents=True)
    monkeypatch.setattr(os, "access", lambda path, mode: False)
    with pytest.raises(PermissionError, match=rf"^-o .*: cannot write in {tmp_path} \("):
        output_paths.check_output_file(tmp_path / "v.gif", "-o")


def test_output_folder_checks(tmp_path, monkeypatch):
    afile = tmp_path / "afile"
    afile.write_text("x")
    with pytest.raises(NotADirectoryError, match=r"^--out .*afile is a file, not a folder"):
        output_paths.check_output_folder(afile, "--out")
    with pytest.raises(NotADirectoryError, match="afile is a file"):
        output_paths.check_output_folder(afile / "run", "--out")
    assert output_paths.check_output_folder(tmp_path / "a" / "b", "--out") == tmp_path / "a" / "b"
    monkeypatch.setattr(os, "access", lambda path, mode: False)
    with pytest.raises(PermissionError, match="cannot write in"):
        output_paths.check_output_folder(tmp_path, "--out")


def _one_error(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def test_render_into_a_folder_that_cannot_be_made_fails_before_rendering(
    tmp_path, monkeypatch, capsys
):
    def render(*args, **kwargs):
        raise AssertionError("rendered before the output was checked")

    monkeypatch.setattr("mimic_envs.video.render_reference", render)
    (tmp_path / "afile").write_text("x")
    out = tmp_path / "afile" / "flip.gif"
    assert main(["render", "Trot", "--robot", "go2", "-o", str(out)]) == 2
    assert _one_error(capsys).startswith(f"error: -o {out}: ")


def test_eval_video_is_checked_before_the_policy_is_loaded(tmp_path, capsys):
    monkey = tmp_path / "no policy here"
    (tmp_path / "afile").write_text("x")
    video = tmp_path / "afile" / "v.mp4"
    argv = ["eval", "MimicGo2-Trot-v0", "--policy", str(monkey), "--video", str(video)]
    assert main(argv) == 2
    assert _one_error(capsys).startswith(f"error: --video {video}: ")


def test_train_out_that_is_a_file_is_one_line_naming_out(tmp_path, monkeypatch, capsys):
    seen = record_trainer_calls(monkeypatch)
    afile = tmp_path / "afile"
    afile.write_text("x")
    assert main(["train", "MimicGo2-Trot-v0", "--out", str(afile), "--no-progress"]) == 2
    assert (
        _one_error(capsys) == f"error: --out {afile} is a file, not a folder; choose another --out"
    )
    assert seen == []


def test_propose_checks_out_before_any_call_and_refuses_an_existing_file(
    tmp_path, monkeypatch, capsys
):
    from reference_gen import proposer

    def propose(*args, **kwargs):
        raise AssertionError("proposed before --out was checked")

    precious = tmp_path / "precious.json"
    precious.write_text('{"my": "data"}')
    args = ["propose", "--backend", "offline", "--robot", "go2", "--n", "1", "--dry-run"]
    with monkeypatch.context() as patch:
        patch.setattr(proposer, "propose_skills", propose)
        assert main([*args, "--out", str(precious)]) == 2
        assert "pass --overwrite" in _one_error(capsys)
        (tmp_path / "afile").write_text("x")
        assert main([*args, "--out", str(tmp_path / "afile" / "p.json")]) == 2
        assert _one_error(capsys).startswith("error: --out ")
    assert json.loads(precious.read_text()) == {"my": "data"}
    main([*args, "--out", str(precious), "--overwrite"])
    assert "proposals" in json.loads(precious.read_text())


@pytest.mark.parametrize(("name", "text"), [("bad.toml", "a = [\n"), ("bad.json", "{")])
def test_a_config_file_that_does_not_parse_is_named(tmp_path, capsys, name, text):
    path = tmp_path / name
    path.write_text(text)
    assert main(["train", "MimicGo2-Trot-v0", "--config", str(path)]) == 2
    kind = "TOML" if name.endswith(".toml") else "JSON"
    assert _one_error(capsys).startswith(f"error: config file {path} is not valid {kind}: ")


# -------------------------------------------------------------------------------- aliases


@pytest.mark.parametrize(
    ("argv", "dest"),
    [
        (["export", "run", "--output", "x.onnx"], "out"),
        (["export", "run", "-o", "x.onnx"], "out"),
        (["render", "Trot", "--out", "x.gif"], "output"),
        (["render", "Trot", "--output", "x.gif"], "output"),
    ],
)
def test_output_flag_aliases(argv, dest):
    parser, _ = build_parser()
    args = parser.parse_args(argv)
    assert isinstance(args, argparse.Namespace) and getattr(args, dest) == Path(argv[-1])
