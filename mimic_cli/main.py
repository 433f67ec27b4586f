"""Entry point of the ``mimic`` command.

Subcommands live one per module in :mod:`mimic_cli.commands`; each module defines ``NAME``,
``HELP``, ``ORDER`` (position in ``mimic --help``), ``add_arguments(parser)`` and
``run(args) -> int``. Heavy imports happen inside ``run`` so ``mimic --help`` stays fast.

Errors a user can act on (bad names, missing files, malformed references, a missing API key)
are printed as one line, ``error: <what> ; <fix>``, and exit with status 2.
"""

from __future__ import annotations

import os

# Offscreen rendering (mimic render, eval --video, demo): without a display MuJoCo's default
# GLFW backend cannot create a context, so pick EGL before anything imports mujoco. An explicit
# MUJOCO_GL (egl, osmesa, glfw) always wins.
if "MUJOCO_GL" not in os.environ and not (
    os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
):
    os.environ["MUJOCO_GL"] = "egl"

import argparse
import importlib
import pkgutil
import sys
import warnings
from collections.abc import Sequence
from types import ModuleType

from mimic_cli import commands

EXIT_ERROR = 2


class CommandError(Exception):
    """A user-facing failure: printed as one line, exit status 2."""


def _command_modules() -> list[ModuleType]:
    mods = []
    for info in pkgutil.iter_modules(commands.__path__):
        if info.name.startswith("_"):
            continue
        mod = importlib.import_module(f"{commands.__name__}.{info.name}")
        if hasattr(mod, "NAME") and hasattr(mod, "run"):
            mods.append(mod)
    return sorted(mods, key=lambda m: (getattr(m, "ORDER", 100), m.NAME))


def build_parser() -> tuple[argparse.ArgumentParser, dict[str, ModuleType]]:
    """The argument parser with every discovered subcommand."""
    parser = argparse.ArgumentParser(
        prog="mimic",
        description="MimicAgent: quadruped skills from text (Unitree Go2 / Go2-W).",
    )
    from mimic_envs import __version__

    parser.add_argument("--version", action="version", version=f"mimicagent {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    table: dict[str, ModuleType] = {}
    for mod in _command_modules():
        p = sub.add_parser(
            mod.NAME, help=mod.HELP, description=getattr(mod, "DESCRIPTION", mod.HELP)
        )
        mod.add_arguments(p)
        table[mod.NAME] = mod
    return parser, table


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``mimic`` with ``argv`` (default: ``sys.argv[1:]``); returns the exit status."""
    parser, table = build_parser()
    args = parser.parse_args(argv)
    warnings.formatwarning = _one_line_warning
    if not args.command:
        parser.print_help()
        return EXIT_ERROR
    try:
        return int(table[args.command].run(args) or 0)
    except BrokenPipeError:  # output piped into `head` and closed early
        sys.stderr.close()
        return 0
    except KeyboardInterrupt as exc:  # a trainer's says what it trained and saved
        print(str(exc) or "interrupted", file=sys.stderr)
        return 130
    except (CommandError, ValueError, LookupError, OSError, ImportError) as exc:
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else str(exc)
        print(f"error: {msg}", file=sys.stderr)
        return EXIT_ERROR


def _one_line_warning(
    message: Warning | str, category: type, *args: object, **kwargs: object
) -> str:
    """A warning as the CLI prints it: ``warning: <message>``, one line, no source path."""
    return f"warning: {message}\n"


if __name__ == "__main__":
    sys.exit(main())
