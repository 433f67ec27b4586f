"""``mimic --help``, ``mimic <cmd> --help`` and ``--version`` import nothing heavy; Ctrl-C
while the parser is built is one line; help texts state their defaults."""

from __future__ import annotations

import json
import subprocess
import sys
from importlib import metadata

import pytest

from mimic_cli import main as cli
from mimic_cli.main import build_parser, main, subcommand_parser

HEAVY = ("numpy", "mujoco", "gymnasium", "torch", "mimic_envs", "reference_gen", "anthropic")

_PROBE = """
import json, sys
from mimic_cli.main import build_parser, subcommand_parser
parser, table = build_parser()
parser.format_help()
for name in table:
    subcommand_parser(parser, name).format_help()
print(json.dumps(sorted(m for m in sys.modules if m.split(".")[0] in {heavy!r})))
"""


def test_help_of_every_command_imports_nothing_heavy():
    probe = _PROBE.format(heavy=set(HEAVY))
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          check=True, timeout=120)  # fmt: skip
    assert json.loads(done.stdout) == []


def test_version_is_the_installed_distributions(capsys):
    with pytest.raises(SystemExit) as caught:
        main(["--version"])
    assert caught.value.code == 0
    assert capsys.readouterr().out == f"mimicagent {metadata.version('mimicagent')}\n"


def test_version_falls_back_to_the_source_tree(monkeypatch):
    def missing(name):
        raise metadata.PackageNotFoundError(name)

    monkeypatch.setattr(metadata, "version", missing)
    from mimic_envs import __version__

    assert cli.version() == __version__


def test_ctrl_c_while_the_parser_is_built_is_one_line(monkeypatch, capsys):
    def interrupted():
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "_command_modules", interrupted)
    assert main(["list"]) == 130
    assert capsys.readouterr().err == "interrupted\n"


@pytest.mark.parametrize(
    ("command", "flag", "default"),
    [
        ("eval", "--seed", "(default: 0)"),
        ("render", "--fps", "(default: 30)"),
        ("render", "--width", "(default: 640)"),
        ("render", "--height", "(default: 480)"),
        ("view", "--seed", "(default: 0)"),
        ("view", "--host", "(default: 127.0.0.1;"),
        ("train", "--device", "(default: the trainer's config device, cpu)"),
        ("propose", "--concurrency", "(default: 4)"),
        ("propose", "--batch-size", "(default: 10)"),
        ("propose", "--max-loops", "(default: 3)"),
        ("propose", "--token-budget", "(default: 400000;"),
    ],
)
def test_help_states_the_default(command, flag, default):
    parser, _ = build_parser()
    sub = subcommand_parser(parser, command)
    helps = {s: a.help or "" for a in sub._actions for s in a.option_strings}
    assert default in helps[flag]


def test_ctrl_c_inside_an_import_that_became_an_import_error_is_an_interrupt(monkeypatch, capsys):
    def run(args):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt:
            raise ImportError("Importing the numpy C-extensions failed.") from None

    monkeypatch.setattr("mimic_cli.commands.info.run", run)
    assert main(["info", "go2"]) == 130
    assert capsys.readouterr().err == "interrupted\n"
