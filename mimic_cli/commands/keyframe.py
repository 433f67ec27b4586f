"""``mimic keyframe [SKILL|FILE] --robot go2w``: the keyframe editor in the browser."""

from __future__ import annotations

import argparse
import shlex
from pathlib import Path

from mimic_cli.arguments import user_path

NAME = "keyframe"
HELP = "author or edit a reference by hand in a browser editor (needs the [ui] extra)"
ORDER = 35


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "motion",
        nargs="?",
        help="a skill name, an env id, a reference .npz, a session .json or a program .py "
        "(default: a new motion, standing)",
    )
    p.add_argument("--robot", help="go2 or go2w (default go2w for a new motion)")
    p.add_argument("--port", type=int, default=8080, help="port to serve on (default 8080)")
    p.add_argument(
        "--host",
        default="127.0.0.1",
        help="interface to listen on (default 127.0.0.1; 0.0.0.0 to reach it from other machines)",
    )
    p.add_argument("--ghost", help="a reference shown translucent beside the robot")
    p.add_argument(
        "--autosave",
        type=user_path,
        help="write the session (.json) here after every edit; an existing file only when it "
        "is the session being opened (resume with `mimic keyframe S.json --autosave S.json`)",
    )
    p.add_argument(
        "--max-keyframes",
        type=int,
        help="open a reference as at most this many keyframes (coarser, easier to edit; by "
        "default as many as reproduce it within 0.5 mm / 0.002 rad)",
    )
    p.add_argument(
        "--duration", type=float, default=1.0, help="new motion: seconds, 0.1 to 60 (default 1)"
    )
    p.add_argument("--cyclic", action="store_true", help="new motion: it repeats")


def open_session(text: str, robot: str | None, max_keyframes: int | None = None):
    """A KeyframeSession from a skill / env id / file path.

    Raises:
        ValueError: ``robot`` contradicts the robot of a session file or program.
    """
    from mimic_cli.commands.render import resolve_reference
    from mimic_envs.robots import normalize_name
    from reference_gen.keyframes import KeyframeSession

    path = Path(text).expanduser()
    if path.suffix == ".json":
        session = KeyframeSession.from_file(path)
        if robot is not None and normalize_name(robot) != session.spec.name:
            raise ValueError(
                f"{path} is a {session.spec.name} session; open it with --robot "
                f"{session.spec.name}, or leave --robot out"
            )
        return session
    if path.suffix in (".npz", ".py") or path.is_file():
        return KeyframeSession.from_file(path, robot=robot, max_keyframes=max_keyframes)
    return KeyframeSession.from_reference(
        resolve_reference(text, robot), max_keyframes=max_keyframes
    )


def check_autosave(autosave: Path, motion: str | None) -> Path:
    """The autosave path, refused before anything is written when saving there would lose a
    file: it must end in ``.json``, sit in an existing folder, and be new unless it is the
    session file being opened (resuming it).

    Raises:
        ValueError: with the path and what to do instead.
    """
    path = autosave.expanduser()
    if path.suffix != ".json":
        raise ValueError(
            f"--autosave {autosave}: the autosave file is a keyframe session and must end in "
            ".json (e.g. --autosave flip.json)"
        )
    if not path.parent.is_dir():
        raise ValueError(f"--autosave {autosave}: folder {path.parent} does not exist")
    opened = Path(motion).expanduser() if motion else None
    resuming = opened is not None and opened.is_file() and opened.resolve() == path.resolve()
    if path.exists() and not resuming:
        again = shlex.quote(str(autosave))
        raise ValueError(
            f"{autosave} exists; resume with `mimic keyframe {again} --autosave {again}` "
            "or pick a new path"
        )
    return path


def opening_notes(session) -> list[str]:
    """Lines to print when the editor opens ``session``: its open note, and why saving it to
    the registry or as a program would be refused as it stands (it opens all the same)."""
    notes = [f"note: {session.open_note}"] if session.open_note else []
    error = session.check().error
    if error is not None and error.kind in ("not_closed", "discontinuity"):
        notes.append(f"note: saving or exporting is refused until this is fixed: {error.message}")
    return notes


def run(args: argparse.Namespace) -> int:
    from mimic_cli.ui import require_viser, start_server

    require_viser()
    from mimic_cli.commands.render import resolve_reference
    from mimic_cli.ui.editor import AutosaveFile, KeyframeEditor, wait_forever
    from mimic_envs.robots import normalize_name
    from reference_gen.keyframes import KeyframeSession

    autosave = None
    if args.autosave is not None:
        path = check_autosave(args.autosave, args.motion)
        # an existing file is the session being opened: the version read now may be replaced
        autosave = AutosaveFile(path, resume=path.exists())
    if args.motion:
        if args.max_keyframes is not None and args.max_keyframes < 2:
            raise ValueError(f"--max-keyframes must be >= 2, got {args.max_keyframes}")
        session = open_session(args.motion, args.robot, args.max_keyframes)
    else:
        session = KeyframeSession(
            normalize_name(args.robot or "go2w"), duration_s=args.duration, cyclic=args.cyclic
        )
    robot = session.spec.name
    server, url = start_server(args.host, args.port)
    editor = KeyframeEditor(
        server,
        session,
        loader=lambda text: open_session(text, robot),
        ghost_loader=lambda text: resolve_reference(text, robot),
        autosave=autosave,
    )
    if args.ghost:
        editor.panel.ghost_text.value = args.ghost
        editor.set_ghost(args.ghost, True)
        editor.panel.ghost.value = True
    for note in opening_notes(session):
        print(note, flush=True)
    print(f"keyframe editor for {robot} ({len(session.keyframes)} keyframes): {url}", flush=True)
    print("Ctrl-C to stop", flush=True)
    wait_forever(server, editor)
    return 0
