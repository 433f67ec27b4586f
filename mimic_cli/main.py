"""Entry point of the ``mimic`` command.

Subcommands live one per module in :mod:`mimic_cli.commands`; each module defines ``NAME``,
``HELP``, ``ORDER`` (position in ``mimic --help``), ``add_arguments(parser)`` and
``run(args) -> int``. Heavy imports happen inside ``run`` so ``mimic --help`` stays fast.

Errors a user can act on (bad names, missing files, malformed references, a missing API key,
an API request refused for good) are printed as one line, ``error: <what> ; <fix>``, and exit
with status 2. An LLM API failure that retries did not cure (overload, server errors) is one
``error:`` line too, exit status 1. When the failed or interrupted run wrote a transcript
(the exception's ``transcript_path``), the line ends with ``; transcript: <path>``.
"""

from __future__ import annotations

import os
import sys

# Offscreen rendering (mimic render, eval --video, demo): on Linux without a display MuJoCo's
# default GLFW backend cannot create a context, so pick EGL before anything imports mujoco.
# macOS and Windows have no EGL (MuJoCo refuses MUJOCO_GL=egl there) and render through their
# own GL without a display variable. An explicit MUJOCO_GL (egl, osmesa, glfw) always wins.
if (
    sys.platform.startswith("linux")
    and "MUJOCO_GL" not in os.environ
    and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
):
    os.environ["MUJOCO_GL"] = "egl"

import argparse
import importlib
import pkgutil
import warnings
from collections.abc import Sequence
from types import ModuleType

from mimic_cli import commands

EXIT_ERROR = 2
EXIT_FAILED = 1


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
        print((str(exc) or "interrupted") + _transcript_note(exc), file=sys.stderr)
        return 130
    except (CommandError, ValueError, LookupError, OSError, ImportError) as exc:
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else str(exc)
        print(f"error: {msg}{_transcript_note(exc)}", file=sys.stderr)
        return EXIT_ERROR
    except Exception as exc:
        line = _llm_error_line(exc)
        if line is None:
            raise
        print(f"error: {line}{_transcript_note(exc)}", file=sys.stderr)
        return EXIT_ERROR if _is_fatal_status(exc) else EXIT_FAILED


def _transcript_note(exc: BaseException) -> str:
    path = getattr(exc, "transcript_path", None)
    return f"; transcript: {path}" if path else ""


def _is_anthropic_api_error(exc: BaseException) -> bool:
    """An ``anthropic.APIError`` (status, connection, time-out), without importing the SDK."""
    return any(
        c.__name__ == "APIError" and c.__module__.split(".")[0] == "anthropic"
        for c in type(exc).__mro__
    )


def _is_fatal_status(exc: BaseException) -> bool:
    from reference_gen.agents.calls import FATAL_STATUS

    return getattr(exc, "status_code", None) in FATAL_STATUS


def _llm_error_line(exc: Exception) -> str | None:
    """The one line of an LLM failure (LLMCallFailed, an SDK error), else None (a bug)."""
    calls = sys.modules.get("reference_gen.agents.calls")  # loaded by whatever raised one
    if calls is not None and isinstance(exc, calls.LLMCallFailed):
        return str(exc)
    if _is_anthropic_api_error(exc):
        from reference_gen.agents.calls import describe_api_error

        return describe_api_error(exc)
    return None


def _one_line_warning(
    message: Warning | str, category: type, *args: object, **kwargs: object
) -> str:
    """A warning as the CLI prints it: ``warning: <message>``, one line, no source path."""
    return f"warning: {message}\n"


if __name__ == "__main__":
    sys.exit(main())
