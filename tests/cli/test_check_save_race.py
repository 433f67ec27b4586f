"""Two `mimic check --save Same` at once: the one whose name was taken after its check says
so in CLI words (--overwrite), and with --json still prints the documented JSON."""

from __future__ import annotations

import json

import pytest

from mimic_cli.main import main
from mimic_envs import references
from mimic_envs.references import ReferenceExistsError
from tests.cli.test_check_save import STAND

real_save = references.save


@pytest.fixture
def other_process_wins(monkeypatch):
    """``references.save`` as the loser of the race sees it: the other process saved the name
    just after this one's check, and the registry refuses in its own (keyword) words."""

    def save(reference, **kwargs):
        real_save(references.load("go2", "Trot"), skill=reference.skill)
        path = references.find("go2", reference.skill)
        raise ReferenceExistsError(f"{path} already exists; pass overwrite=True to replace it")

    monkeypatch.setattr(references, "save", save)


def test_the_loser_names_the_cli_flag(write_program, capsys, other_process_wins):
    assert main(["check", write_program(STAND), "--robot", "go2", "--save", "Same"]) == 2
    captured = capsys.readouterr()
    assert captured.out.startswith("PASSED")
    path = references.find("go2", "Same")
    assert captured.err.strip() == (
        f"error: reference go2/Same already exists at {path}; pass --overwrite to replace it, "
        "or choose another name"
    )
    assert references.load("go2", "Same").meta["prompt"] != ""  # the winner's, untouched


def test_the_loser_prints_the_documented_json(write_program, capsys, other_process_wins):
    args = ["check", write_program(STAND), "--robot", "go2", "--save", "Same", "--json"]
    assert main(args) == 2
    captured = capsys.readouterr()
    data = json.loads(captured.out)  # stdout is the JSON alone
    path = references.find("go2", "Same")
    assert data["passed"] is True and data["saved"] is None and data["deleted"] == []
    assert data["not_saved"] == (
        f"reference go2/Same already exists at {path}; pass --overwrite to replace it, or "
        "choose another name"
    )
    assert captured.err.strip() == f"error: {data['not_saved']}"
    assert "overwrite=True" not in captured.out + captured.err
