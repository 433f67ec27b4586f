"""``mimic remove SKILL --robot R``: delete one of your references (asks first).

Only user references (``$MIMIC_HOME/references``) can be removed, never the built-in ones.
``--yes`` skips the question, for scripts; without it and without a terminal to ask on, the
command refuses. Exit status: 0 removed, 1 declined, 2 error.
"""

from __future__ import annotations

import argparse
import sys

NAME = "remove"
HELP = "remove one of your references (e.g. the demo's DemoTrot); built-ins stay"
ORDER = 12


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("skill", help="the skill name, e.g. DemoTrot (see `mimic list`)")
    p.add_argument("--robot", required=True, help="go2 or go2w")
    p.add_argument("-y", "--yes", action="store_true", help="do not ask for confirmation")


def run(args: argparse.Namespace) -> int:
    from mimic_envs.references import env_id, find, remove
    from mimic_envs.robots import normalize_name

    robot = normalize_name(args.robot)
    path = find(robot, args.skill, source="user")
    if path is not None and not args.yes:
        if not sys.stdin.isatty():
            raise ValueError(
                f"not removing {path} without confirmation: no terminal to ask on; pass --yes"
            )
        try:
            answer = input(f"remove {env_id(robot, args.skill)} ({path})? [y/N] ")
        except EOFError:
            answer = ""
        if answer.strip().lower() not in ("y", "yes"):
            print("nothing removed")
            return 1
    removed = remove(robot, args.skill)
    for p in removed:
        print(f"removed {p}")
    if find(robot, args.skill, source="builtin") is not None:
        print(f"the built-in {env_id(robot, args.skill)} is visible again")
    return 0
