"""``mimic distill ENV_ID --teacher DIR``: DAgger, teacher -> deployable student policy."""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "distill"
HELP = "distil a privileged teacher policy into a deployable student (DAgger)"
ORDER = 45


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("env_id", help="e.g. MimicGo2W-WheelieRoll-v0")
    p.add_argument(
        "--teacher", type=Path, required=True, help="teacher policy folder (mimic train --out)"
    )
    p.add_argument("--steps", type=int, help="environment steps (default: the dagger trainer's)")
    p.add_argument("--out", type=Path, help="run folder (default runs/<env>-student-s<seed>)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--config", type=Path, help="JSON or TOML file of dagger config overrides")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--env-arg", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument(
        "--randomize",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="domain randomization and observation noise while distilling, as the paper "
        "trains both stages (default on; --no-randomize turns them off)",
    )
    from mimic_cli.commands.train import add_overwrite

    add_overwrite(p)
    p.add_argument("--no-progress", action="store_true")


def run(args: argparse.Namespace) -> int:
    from mimic_cli.commands import train

    args.trainer = "dagger"
    if args.out is None:
        args.out = Path("runs") / f"{args.env_id.split(':')[-1]}-student-s{args.seed}"
    return train.run(args)
