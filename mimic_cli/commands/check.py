"""``mimic check PROGRAM.py --robot go2w``: execute a trajectory program and unit-test it.

``--robot`` may be left out when the program states its robot (``ROBOT = "go2w"``, as the
keyframe editor writes it); a ``--robot`` that contradicts it is refused. Exit status: 0
passed, 1 failed a unit test, 2 error (the program could not execute, or a usage error).
``--json`` includes ``"isolation"``: the sandbox's active OS layers (empty, with
``"isolation_not_reached"`` saying why, when no sandbox child ran the program). ``--save
SKILL`` refuses a taken name before the program runs (``--overwrite`` replaces your
reference of that name, deleting its generation transcript, or shadows a built-in one) and says
``not saved`` when the check fails; with ``--json`` it adds ``"saved"`` (the reference file,
or null and ``"not_saved"``: why, a save that failed included: that exits 2 after the JSON)
and ``"deleted"`` (the transcript files it deleted).
``--frames`` defaults to one frame per env control step (at least 150).
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mimic_cli.arguments import user_path

NAME = "check"
HELP = "run a trajectory program through the executor and the task-agnostic unit tests"
ORDER = 20


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("program", type=user_path, help="trajectory program (.py)")
    p.add_argument(
        "--robot", help="go2 or go2w (default: the program's ROBOT constant, if it has one)"
    )
    p.add_argument(
        "--frames",
        type=int,
        help="keyframes to sample (default: one per env control step, at least 150; "
        "fewer than one per step warns)",
    )
    p.add_argument(
        "--config",
        default="C4",
        help="unit-test configuration C0-C4, C6 (+ slip) or C7 (+ speed, dynamics); default C4",
    )
    p.add_argument("--aerial", choices=["yes", "no"], help="override the program's AERIAL")
    p.add_argument("--json", action="store_true", help="print the full report as JSON")
    p.add_argument(
        "--save", metavar="SKILL", help="save the reference under this skill name if it passes"
    )
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="with --save: replace your reference of that name, or shadow a built-in one",
    )
    p.add_argument(
        "--unsafe-no-isolation",
        action="store_true",
        help="run LLM-written code even where the sandbox cannot use seccomp (not recommended)",
    )


def isolation_not_reached(report: Any) -> str | None:
    """Why no sandbox child ran the program (a program the static check refused never reaches
    it), or ``None`` when one did."""
    if "fork" in report.timings_ms or report.error is None:
        return None
    return "the sandbox failed" if report.error.kind == "sandbox" else "refused by the static check"


def isolation_line(report: Any) -> str:
    """``isolation: <layers>`` of the sandbox child that ran the program, or why none ran."""
    why = isolation_not_reached(report)
    if why is not None:
        return f"isolation: not reached ({why})"
    layers = report.isolation or ["none (--unsafe-no-isolation)"]
    return f"isolation: {'; '.join(layers)}"


@dataclass(frozen=True)
class Saved:
    """What ``--save`` wrote and what it deleted."""

    path: Path
    """The reference file saved."""
    env_id: str
    deleted: tuple[Path, ...] = ()
    """The replaced reference's generation transcript, when saving deleted it."""

    def line(self) -> str:
        """The ``saved ...`` line to print."""
        text = f"saved {self.path}; env id: {self.env_id}"
        for gone in self.deleted:
            text += f"; deleted {gone.name} (it described the replaced reference)"
        return text

    def to_dict(self) -> dict[str, Any]:
        """``--json``'s ``"saved"`` (path) and ``"deleted"`` (paths) entries."""
        return {"saved": str(self.path), "deleted": [str(p) for p in self.deleted]}


def save_reference(reference: Any, overwrite: bool) -> Saved:
    """Save a passing reference to the user registry, naming the replaced reference's
    generation transcript when saving deleted it.

    Raises:
        ReferenceExistsError: the name was taken after the check before the program ran
            (another process saved it meanwhile); the message names ``--overwrite``.
    """
    from mimic_envs import references
    from mimic_envs.references.registry import transcript_file

    target = references.user_reference_dir() / reference.robot / f"{reference.skill}.npz"
    transcript = transcript_file(target)
    had_transcript = transcript.is_file()
    try:
        path = references.save(reference, overwrite=overwrite)
    except references.SkillNameCaseError:
        raise
    except references.ReferenceExistsError:
        raise _taken_meanwhile(reference.robot, reference.skill) from None
    deleted = (transcript,) if had_transcript and not transcript.exists() else ()
    return Saved(path, references.env_id(reference.robot, reference.skill), deleted)


def _taken_meanwhile(robot: str, skill: str) -> Exception:
    """The error for a name another process saved after ``--save``'s check, in CLI words."""
    from mimic_envs.references import ReferenceExistsError
    from reference_gen.generation_result import taken_name_error

    taken = taken_name_error(robot, skill, "--overwrite")
    if taken is None:  # saved and removed again meanwhile
        taken = ReferenceExistsError(
            f"reference {robot}/{skill} was being saved by another process; run again, "
            "or choose another name"
        )
    return taken


def not_saved_reason(report: Any) -> str:
    """Why ``--save`` saved nothing for a report that did not pass."""
    return "the program did not execute" if report.error else "the reference failed its unit tests"


def save_entries(
    args: argparse.Namespace, report: Any, saved: Saved | None, failed: OSError | None = None
) -> dict[str, Any]:
    """``--json``'s entries for ``--save``: ``"saved"`` (the path, or null with
    ``"not_saved"`` saying why: the report's failure, else ``failed``, the save's error) and
    ``"deleted"`` (paths); none without ``--save``."""
    if not args.save:
        return {}
    if saved is None:
        why = str(failed) if failed is not None else not_saved_reason(report)
        return {"saved": None, "not_saved": why, "deleted": []}
    return saved.to_dict()


USAGE_ERRORS = (ValueError, LookupError, OSError, ImportError)
"""The errors of a command line that cannot run (printed as one line, exit status 2)."""


def usage_error_json(message: str, args: argparse.Namespace | None = None) -> str:
    """``--json``'s output for a command line that cannot run (a bad flag, a missing program
    file, a taken ``--save`` name, no sandbox): the keys of a report that did not pass, its
    ``error`` of kind ``"usage"`` with ``message`` (the ``error:`` line on stderr says it too)."""
    entries: dict[str, Any] = {
        "passed": False,
        "score": 0.0,
        "config": getattr(args, "config", None),
        "tests": {},
        "error": {"kind": "usage", "message": message, "line": None, "function": None},
        "figures": {},
        "isolation": [],
        "isolation_not_reached": "a usage error",
    }
    if args is not None and args.save:
        entries |= {"saved": None, "not_saved": message, "deleted": []}
    return json.dumps(entries, indent=2)


def run(args: argparse.Namespace) -> int:
    try:
        return _run(args)
    except USAGE_ERRORS as exc:
        if args.json and not getattr(exc, "json_printed", False):
            msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else str(exc)
            print(usage_error_json(msg, args))
        raise


def _run(args: argparse.Namespace) -> int:
    from mimic_envs.robots import normalize_name
    from reference_gen import CONFIGS, check_program
    from reference_gen.generation_result import taken_name_error
    from reference_gen.keyframes.simplify import program_robot
    from reference_gen.sandbox import require_isolation

    if args.config not in CONFIGS or args.config == "C5":
        raise ValueError(
            "--config must be one of C0-C4, C6, C7 (C5 needs an LLM: mimic generate --config "
            f"C5), got {args.config!r}"
        )
    if not args.program.is_file():
        raise FileNotFoundError(f"program file not found: {args.program}")
    source = args.program.read_text()
    # --robot, else the program's ROBOT constant (read without running it, as mimic keyframe)
    robot = normalize_name(program_robot(args.program, source, args.robot, verb="check"))
    if args.save:  # a taken or invalid name is refused before the program runs
        taken = taken_name_error(robot, args.save, "--overwrite")
        if taken is not None and not args.overwrite:
            raise taken
    require_isolation(args.unsafe_no_isolation)  # one line and exit 2 where seccomp is missing
    aerial = None if args.aerial is None else args.aerial == "yes"
    skill = args.save or "Custom"
    report = check_program(
        source,
        robot,
        frames=args.frames,
        aerial=aerial,
        config=args.config,
        skill=skill,
        meta={"generator": "mimic check", "prompt": ""},
    )
    wants_save = bool(args.save) and report.passed
    if args.json:
        failed: OSError | None = None
        try:
            saved = save_reference(report.reference, args.overwrite) if wants_save else None
        except OSError as exc:  # still the documented JSON, then the error line
            saved, failed = None, exc
        why = isolation_not_reached(report)
        isolation = {"isolation": report.isolation} if why is None else {
            "isolation": [], "isolation_not_reached": why}  # fmt: skip
        entries = report.to_dict() | isolation | save_entries(args, report, saved, failed)
        print(json.dumps(entries, indent=2))
        if failed is not None:
            failed.json_printed = True  # type: ignore[attr-defined]  (the JSON says it)
            raise failed
    else:
        from mimic_cli.report_text import format_unit_tests

        print(format_unit_tests(report.to_dict()))
        print(f"({report.timings_ms.get('total', float('nan')):.1f} ms)")
        print(isolation_line(report))
        if wants_save:  # after the report, so a failed save still shows the verdict
            print(save_reference(report.reference, args.overwrite).line())
        elif args.save:
            print(f"not saved: {not_saved_reason(report)}")
    if report.error is not None:
        return 2  # the program did not execute (the report says why)
    return 0 if report.passed else 1
