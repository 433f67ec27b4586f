"""``mimic list``: every registered reference with its robot, duration, flags and verdict."""

from __future__ import annotations

import argparse
import json
import sys

NAME = "list"
HELP = "list the registered references (built-in and your own) and their env ids"
ORDER = 10


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot", help="only this robot (go2 or go2w)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")


def run(args: argparse.Namespace) -> int:
    from mimic_envs.references import list_references, user_reference_dir

    entries = list_references(args.robot)
    if args.json:
        rows = [
            {
                "env_id": None if e.error else e.env_id,
                "robot": e.robot,
                "skill": e.skill,
                "source": e.source,
                "path": str(e.path),
                "duration_s": e.duration_s,
                "cyclic": e.cyclic,
                "aerial": e.aerial,
                "passed": e.passed,
                "error": e.error,
            }
            for e in entries
        ]
        print(json.dumps(rows, indent=2))
        return 0
    header = (
        f"{'env id':36s} {'robot':5s} {'dur s':>6s} {'cyclic':6s} {'aerial':6s} {'tests':6s} source"
    )
    print(header)
    print("-" * len(header))
    broken = []
    for e in entries:
        if e.error:
            broken.append(e)
            continue
        verdict = {True: "pass", False: "FAIL", None: "-"}[e.passed]
        print(
            f"{e.env_id:36s} {e.robot:5s} {e.duration_s:6.2f} {'yes' if e.cyclic else 'no':6s} "
            f"{'yes' if e.aerial else 'no':6s} {verdict:6s} {e.source}"
        )
    if not entries:
        print("(no references registered)")
    for e in broken:
        # the registry's reason names the file already, as a rule
        reason = e.error if str(e.path) in e.error else f"{e.path}: {e.error}"
        print(f"unreadable: {reason}", file=sys.stderr)  # a warning: not a row of the table
    print(f"\nuser references: {user_reference_dir()}  (set MIMIC_HOME to change)")
    return 0
