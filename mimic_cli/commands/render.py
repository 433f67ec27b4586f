"""``mimic render SKILL|FILE -o out.mp4``: offscreen video of a kinematic reference."""

from __future__ import annotations

import argparse
from pathlib import Path

from mimic_cli.arguments import did_you_mean, user_path

NAME = "render"
HELP = "render a reference (a registered skill or an .npz file) to .mp4 or .gif"
ORDER = 30


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("reference", help="a .npz file, a skill name (with --robot) or an env id")
    p.add_argument(
        "-o", "--output", "--out", dest="output", type=user_path, required=True,
        help="output .mp4 or .gif",
    )  # fmt: skip
    p.add_argument("--robot", help="robot of a skill name (go2 or go2w); optional if unique")
    p.add_argument(
        "--loops", type=int, help="cycles of a cyclic reference (default: enough for 4 s)"
    )
    p.add_argument("--fps", type=float, default=30.0, help="frames per second (default: 30)")
    p.add_argument("--width", type=int, default=640, help="frame width, px (default: 640)")
    p.add_argument("--height", type=int, default=480, help="frame height, px (default: 480)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing -o file")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def resolve_reference(name: str, robot: str | None = None):
    """A Reference from a file path, ``Mimic<Robot>-<Skill>-v0``, or a skill name.

    Raises:
        LookupError: no such reference (the message names the skills it may have meant:
            ``trot`` -> ``Trot``), or a skill name of several robots without ``robot``.
    """
    import re

    from mimic_envs import references

    path = Path(name).expanduser()
    if path.suffix == ".npz" or path.is_file():
        return references.load_file(path)
    m = re.fullmatch(r"(?:mimic_envs:)?Mimic(Go2W?)-(\w+)-v0", name)
    if m:
        return load_registered(m.group(1), m.group(2))
    if robot:
        return load_registered(robot, name)
    matches = [e for e in references.list_references(include_invalid=False) if e.skill == name]
    if len(matches) == 1:
        return references.load(matches[0].robot, name)
    if not matches:
        known = sorted({e.skill for e in references.list_references(include_invalid=False)})
        hint = did_you_mean(name, known)
        raise LookupError(
            f"no reference named {name!r}; {hint + ' ' if hint else ''}known skills: "
            f"{', '.join(known)}"
        )
    raise LookupError(f"skill {name!r} exists for several robots; pass --robot go2 or --robot go2w")


def load_registered(robot: str, skill: str):
    """The registered reference ``robot``/``skill``; a name that is none of the robot's
    references but close to one (``trot`` for ``Trot``, ``Trott``) is refused naming it.

    Raises:
        LookupError: such a name (before the registry's CamelCase check answers it).
    """
    from mimic_envs import references
    from mimic_envs.robots import normalize_name

    known = [e.skill for e in references.list_references(robot)]  # a broken one: its error
    if skill not in known:
        hint = did_you_mean(skill, known)
        if hint:
            case = "names are case-sensitive: " if skill.lower() in map(str.lower, known) else ""
            raise LookupError(
                f"no reference {skill!r} for robot {normalize_name(robot)!r}; {case}{hint}"
            )
    return references.load(robot, skill)


def run(args: argparse.Namespace) -> int:
    import math

    from mimic_envs.video import MIN_CYCLIC_SECONDS, check_video_path, render_reference

    check_video_path(args.output, "-o", overwrite=args.overwrite)
    if args.loops is not None and args.loops <= 0:
        raise ValueError(f"--loops must be >= 1, got {args.loops}")
    if args.fps <= 0 or args.width <= 0 or args.height <= 0:
        raise ValueError("--fps, --width and --height must be positive")
    ref = resolve_reference(args.reference, args.robot)
    path = render_reference(
        ref,
        args.output,
        fps=args.fps,
        loops=args.loops,
        width=args.width,
        height=args.height,
        progress=not args.no_progress,
    )
    shown = "once, then holds the last frame"
    if ref.cyclic:
        loops = args.loops or max(2, math.ceil(MIN_CYCLIC_SECONDS / ref.duration_s))
        shown = f"x {loops} cycles"
    print(f"wrote {path} ({ref.robot} {ref.skill}, {ref.duration_s:.2f} s {shown})")
    return 0
