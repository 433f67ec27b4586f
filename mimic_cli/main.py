"""Entry point of the ``mimic`` command.

Subcommands live one per module in :mod:`mimic_cli.commands`; each module defines ``NAME``,
``HELP``, ``ORDER`` (position in ``mimic --help``), ``add_arguments(parser)`` and
``run(args) -> int``. Heavy imports happen inside ``run`` so ``mimic --help`` stays fast.

Errors a user can act on (bad names, missing files, malformed references, a missing API key,
an API request refused for good) are printed as one line, ``error: <what> ; <fix>``, and exit
with status 2. An LLM API failure that retries did not cure (overload, server errors) is one
``error:`` line too, exit status 1. When the failed or interrupted run wrote a transcript
(the exception's ``transcript_path``), the line ends with ``; transcript: <path>``.

A usage error (an unknown subcommand, flag or choice) prints the subcommand's usage line and
one ``error:`` line with the names it may have meant, exit status 2. Ctrl-C at any point is
one line and exit status 130.

Output whose reader has gone (``mimic generate ... | head -2``, quitting ``less``) is
dropped from then on (:class:`DroppingStream`): the command still runs to completion (a
generation is still saved) and exits with its own status, without a traceback. That holds for
the commands that only print (``list``, ``info``) too: they finish, and nothing was cut short
but their output, which the reader asked to stop.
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
import contextlib
import importlib
import pkgutil
import warnings
from collections.abc import Iterable, Iterator, Sequence
from types import ModuleType
from typing import Any, NoReturn, TextIO

from mimic_cli import commands
from mimic_cli.arguments import did_you_mean

EXIT_ERROR = 2
EXIT_FAILED = 1
EXIT_INTERRUPTED = 130


class CommandError(Exception):
    """A user-facing failure: printed as one line, exit status 2."""


class UsageExit(SystemExit):
    """A usage error of ``parser``, printed (usage line and ``error:`` line): exit status 2.

    ``message`` is the error without the program name."""

    def __init__(self, parser: argparse.ArgumentParser, message: str) -> None:
        super().__init__(EXIT_ERROR)
        self.parser, self.message = parser, message


class Parser(argparse.ArgumentParser):
    """The parser of ``mimic`` and of its subcommands: an invalid choice (a subcommand, a
    ``--backend``) names the choices it may have meant, and an error raises
    :class:`UsageExit`."""

    def _check_value(self, action: argparse.Action, value: Any) -> None:
        choices = action.choices
        if choices is not None and value not in choices:
            names = [str(c) for c in choices]
            hint = did_you_mean(str(value), names)
            raise argparse.ArgumentError(
                action,
                f"invalid choice: {value!r}{'; ' + hint if hint else ''} (choose from "
                f"{', '.join(names)})",
            )

    def error(self, message: str) -> NoReturn:
        self.print_usage(sys.stderr)
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise UsageExit(self, message)


class _VersionAction(argparse.Action):
    """``--version``: the installed distribution's version, read only when asked for."""

    def __init__(self, option_strings: Sequence[str], dest: str, **kwargs: Any) -> None:
        super().__init__(option_strings, dest, nargs=0, help="show the version and exit")

    def __call__(self, parser: argparse.ArgumentParser, *args: Any, **kwargs: Any) -> None:
        print(f"mimicagent {version()}")
        parser.exit()


def version() -> str:
    """The installed ``mimicagent`` version (package metadata: no simulator import), else
    that of the source tree (``mimic_envs.__version__``)."""
    from importlib import metadata

    try:
        return metadata.version("mimicagent")
    except metadata.PackageNotFoundError:  # run from a source tree that is not installed
        from mimic_envs import __version__

        return __version__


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
    """The argument parser with every discovered subcommand (nothing heavy imported)."""
    parser = Parser(
        prog="mimic",
        description="MimicAgent: quadruped skills from text (Unitree Go2 / Go2-W).",
    )
    parser.add_argument("--version", action=_VersionAction)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    table: dict[str, ModuleType] = {}
    for mod in _command_modules():
        p = sub.add_parser(
            mod.NAME, help=mod.HELP, description=getattr(mod, "DESCRIPTION", mod.HELP)
        )
        mod.add_arguments(p)
        table[mod.NAME] = mod
    return parser, table


def subcommand_parser(
    parser: argparse.ArgumentParser, name: str | None
) -> argparse.ArgumentParser | None:
    """The parser of subcommand ``name`` of ``parser`` (None: no such subcommand)."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return action.choices.get(name) if name else None
    return None


def parse(parser: argparse.ArgumentParser, argv: Sequence[str]) -> argparse.Namespace:
    """``parser.parse_args(argv)``, an unknown flag reported by its subcommand's parser (its
    usage line) with the flags it may have meant.

    Raises:
        UsageExit: a usage error (printed).
    """
    args, extras = parser.parse_known_args(argv)
    if extras:
        owner = subcommand_parser(parser, args.command) or parser
        message = f"unrecognized arguments: {' '.join(extras)}"
        flags = [s for a in owner._actions for s in a.option_strings if s.startswith("--")]
        unknown = next((x.split("=")[0] for x in extras if x.startswith("--")), None)
        hint = did_you_mean(unknown, flags) if unknown else ""
        owner.error(f"{message}; {hint}" if hint else message)
    return args


class DroppingStream:
    """A text stream (``sys.stdout``, ``sys.stderr``) that drops what is written to it once its
    reader has gone (a ``BrokenPipeError``), instead of raising: the file descriptor then
    points at ``os.devnull``, so that what is still buffered goes nowhere too, at exit
    included. Everything else is the wrapped stream's."""

    def __init__(self, stream: TextIO) -> None:
        self.stream = stream
        self.reader_gone = False
        """Whether a write found the reader gone (everything since was dropped)."""

    def write(self, text: str) -> int:
        if not self.reader_gone:
            try:
                return self.stream.write(text)
            except BrokenPipeError:
                self._drop()
        return len(text)

    def writelines(self, lines: Iterable[str]) -> None:
        for line in lines:
            self.write(line)

    def flush(self) -> None:
        if not self.reader_gone:
            try:
                self.stream.flush()
            except BrokenPipeError:
                self._drop()

    def _drop(self) -> None:
        self.reader_gone = True
        try:
            fd = self.stream.fileno()
        except (AttributeError, OSError, ValueError):  # no descriptor (a StringIO)
            return
        devnull = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(devnull, fd)
        finally:
            os.close(devnull)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.stream, name)


@contextlib.contextmanager
def output_dropped_when_closed() -> Iterator[None]:
    """``sys.stdout`` and ``sys.stderr`` as :class:`DroppingStream` while the block runs (and
    flushed at its end, so that a reader gone meanwhile costs no error at exit)."""
    saved = {name: getattr(sys, name) for name in ("stdout", "stderr")}
    wrapped = {
        name: DroppingStream(stream)
        for name, stream in saved.items()
        if stream is not None and not isinstance(stream, DroppingStream)
    }
    for name, stream in wrapped.items():
        setattr(sys, name, stream)
    try:
        yield
    finally:
        for name, stream in wrapped.items():
            stream.flush()
            if getattr(sys, name) is stream:
                setattr(sys, name, saved[name])


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``mimic`` with ``argv`` (default: ``sys.argv[1:]``); returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    with output_dropped_when_closed():
        try:
            return _main(argv)
        except KeyboardInterrupt:  # while the parser was built, before any command ran
            print("interrupted", file=sys.stderr)
            return EXIT_INTERRUPTED


def _main(argv: list[str]) -> int:
    parser, table = build_parser()
    try:
        args = parse(parser, argv)
    except UsageExit as exc:
        mod = table.get(exc.parser.prog.split()[-1])
        json_error = getattr(mod, "usage_error_json", None)
        if json_error is not None and "--json" in argv:  # its --json output, errors too
            print(json_error(exc.message))
        raise
    warnings.formatwarning = _one_line_warning
    if not args.command:
        parser.print_help()
        return EXIT_ERROR
    try:
        return int(table[args.command].run(args) or 0)
    except BrokenPipeError:  # written past sys.stdout (its .buffer, a descriptor)
        print("error: the output was closed before the command finished", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt as exc:  # a trainer's says what it trained and saved
        print((str(exc) or "interrupted") + _transcript_note(exc), file=sys.stderr)
        return EXIT_INTERRUPTED
    except (CommandError, ValueError, LookupError, OSError, ImportError) as exc:
        if _interrupted(exc):  # Ctrl-C inside an import that re-raised it as an ImportError
            print("interrupted", file=sys.stderr)
            return EXIT_INTERRUPTED
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else str(exc)
        print(f"error: {msg}{_transcript_note(exc)}", file=sys.stderr)
        return EXIT_ERROR
    except Exception as exc:
        line = _llm_error_line(exc)
        if line is None:
            raise
        print(f"error: {line}{_transcript_note(exc)}", file=sys.stderr)
        return EXIT_ERROR if _is_fatal_status(exc) else EXIT_FAILED


def _interrupted(exc: BaseException) -> bool:
    """Whether ``exc`` was raised while a KeyboardInterrupt was handled (numpy's import turns an
    interrupted import of its C extension into an ImportError)."""
    seen: set[int] = set()
    cause: BaseException | None = exc
    while cause is not None and id(cause) not in seen:
        if isinstance(cause, KeyboardInterrupt):
            return True
        seen.add(id(cause))
        cause = cause.__cause__ or cause.__context__
    return False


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
