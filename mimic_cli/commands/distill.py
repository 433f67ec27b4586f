"""``mimic distill ENV_ID --teacher DIR``: DAgger, teacher -> deployable student policy."""

from __future__ import annotations

import argparse
from pathlib import Path

from mimic_cli.arguments import user_path

NAME = "distill"
HELP = "distil a privileged teacher policy into a deployable student (DAgger)"
ORDER = 45


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("env_id", help="e.g. MimicGo2W-WheelieRoll-v0")
    p.add_argument(
        "--teacher", type=user_path, required=True, help="teacher policy folder (mimic train --out)"
    )
    p.add_argument(
        "--steps", type=int, help="environment steps (default 500000, dagger's total_steps)"
    )
    p.add_argument("--out", type=user_path, help="run folder (default runs/<env>-student-s<seed>)")
    p.add_argument(
        "--seed", type=int, help="training seed (default 0, or the seed of a --config run)"
    )
    p.add_argument("--config", type=user_path, help="JSON or TOML file of dagger config overrides")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one dagger config field (JSON value), e.g. --set num_envs=4",
    )
    p.add_argument(
        "--env-arg",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="env constructor argument (JSON value) over the teacher's, e.g. "
        "--env-arg reference=ref.npz",
    )
    p.add_argument(
        "--randomize",
        action=argparse.BooleanOptionalAction,
        help="domain randomization and observation noise while distilling, as the paper "
        "trains both stages (default on; --no-randomize turns them off)",
    )
    from mimic_cli.commands.train import add_overwrite

    add_overwrite(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from mimic_cli.commands import train

    args.trainer = "dagger"
    if args.out is None:  # named by the seed train.run will use (a --config run's own)
        record = train.run_record(args) or {}
        seed = args.seed if args.seed is not None else int(record.get("seed") or 0)
        args.out = Path("runs") / f"{args.env_id.split(':')[-1]}-student-s{seed}"
    return train.run(args)
