"""``mimic info ROBOT``: the robot's joints, limits, gains, heights and model file."""

from __future__ import annotations

import argparse

NAME = "info"
HELP = "describe a robot (joints, limits, PD gains, standing height)"
ORDER = 11


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("robot", help="go2 or go2w")


def run(args: argparse.Namespace) -> int:
    from mimic_envs import robots

    spec = robots.load(args.robot)
    print(spec.describe())
    print(f"model file: {spec.xml_path}")
    return 0
