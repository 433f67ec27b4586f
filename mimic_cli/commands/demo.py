"""``mimic demo``: prompt -> reference -> env -> short PPO run -> evaluation, offline."""

from __future__ import annotations

import argparse
import dataclasses

from mimic_cli.arguments import user_path

NAME = "demo"
HELP = "run the whole pipeline on the offline default (no API key) in under 5 minutes"
ORDER = 1


def add_arguments(p: argparse.ArgumentParser) -> None:
    from mimic_cli.demo import DemoArgs

    d = DemoArgs()
    p.add_argument("--out", type=user_path, default=d.out, help=f"output folder (default {d.out})")
    p.add_argument("--prompt", default=d.prompt, help="skill prompt (offline: a built-in skill)")
    p.add_argument("--robot", default=d.robot, help=f"go2 or go2w (default {d.robot})")
    p.add_argument(
        "--steps",
        type=int,
        default=d.steps,
        help=f"PPO steps (default {d.steps:,}; training stops here or when --minutes runs out)",
    )
    p.add_argument(
        "--minutes",
        type=float,
        default=d.minutes,
        help=f"time budget of the whole demo, min (default {d.minutes:g}); training gets what "
        "evaluation and videos leave",
    )
    p.add_argument(
        "--seed",
        type=int,
        default=d.seed,
        help=f"seed of training and evaluation (default {d.seed})",
    )
    p.add_argument(
        "--episodes",
        type=int,
        default=d.episodes,
        help=f"evaluation episodes (default {d.episodes})",
    )
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="write into an --out that holds files that are not an earlier demo's, replacing "
        "its summary.md, eval.json, videos, pictures and run/ (other files stay; without it "
        "such a folder is refused)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")


def run(args: argparse.Namespace) -> int:
    from mimic_cli.demo import DemoArgs, run_demo

    fields = {f.name for f in dataclasses.fields(DemoArgs)}
    values = {k: v for k, v in vars(args).items() if k in fields}
    run_demo(DemoArgs(**values, progress=not args.no_progress))
    return 0
