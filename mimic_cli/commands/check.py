"""``mimic check PROGRAM.py --robot go2w``: execute a trajectory program and unit-test it.

Exit status: 0 passed, 1 failed a unit test, 2 error (the program could not execute, or a
usage error).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

NAME = "check"
HELP = "run a trajectory program through the executor and the task-agnostic unit tests"
ORDER = 20


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("program", type=Path, help="trajectory program (.py)")
    p.add_argument("--robot", required=True, help="go2 or go2w")
    p.add_argument("--frames", type=int, default=150, help="keyframes to sample (default 150)")
    p.add_argument("--config", default="C4", help="unit-test configuration C0-C4 (default C4)")
    p.add_argument("--aerial", choices=["yes", "no"], help="override the program's AERIAL")
    p.add_argument("--json", action="store_true", help="print the full report as JSON")
    p.add_argument(
        "--save", metavar="SKILL", help="save the reference under this skill name if it passes"
    )
    p.add_argument(
        "--overwrite", action="store_true", help="with --save: replace an existing skill"
    )


def run(args: argparse.Namespace) -> int:
    from mimic_envs import references
    from mimic_envs.robots import normalize_name
    from reference_gen import CONFIGS, check_program

    robot = normalize_name(args.robot)
    if args.config not in CONFIGS or args.config == "C5":
        raise ValueError(
            f"--config must be one of C0-C4 (C5 needs an LLM: mimic generate --config C5), "
            f"got {args.config!r}"
        )
    if not args.program.is_file():
        raise FileNotFoundError(f"program file not found: {args.program}")
    source = args.program.read_text()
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
    if args.json:
        print(json.dumps(report.to_dict(), indent=2))
    else:
        from mimic_cli.report_text import format_unit_tests

        print(format_unit_tests(report.to_dict()))
        print(f"({report.timings_ms.get('total', float('nan')):.1f} ms)")
    if report.passed and args.save:
        path = references.save(report.reference, overwrite=args.overwrite)
        if not args.json:
            print(f"saved {path}; env id: {references.env_id(robot, skill)}")
    if report.error is not None:
        return 2  # the program did not execute (the report says why)
    return 0 if report.passed else 1
