"""Session files (``.json``): a keyframe session's keyframes and timing, for autosave and reopening.

Layout: ``{"format": "mimic-keyframes/1", "robot", "skill", "duration_s", "cyclic", "aerial",
"cycle_offset": [x, y, yaw], "frames", "editing_time_s", "keyframes": [Keyframe.to_dict()]}``
(``frames`` null: one per control step, following the duration).

A file whose duration is under the shortest reference (0.1 s; earlier versions wrote them,
though no reference could be made of one) opens with that duration and says so in the
session's ``open_note``.
"""

from __future__ import annotations

import json
from pathlib import Path

from mimic_envs.ground.files import write_json_atomic
from mimic_envs.references import MIN_DURATION_S
from reference_gen.keyframes.keyframe import Keyframe

DEFAULT_SKILL = "KeyframedMotion"
"""Skill name of a new session, and of a session file that names none (``Custom`` is reserved:
``Mimic<Robot>-Custom-v0`` loads any file)."""

FORMAT = "mimic-keyframes/1"
"""``format`` of a session file."""


def session_to_dict(session) -> dict:
    """The session as JSON-ready data."""
    kfs, t = session.snapshot()
    return {
        "format": FORMAT,
        "robot": session.spec.name,
        "skill": session.skill,
        "duration_s": t.duration_s,
        "cyclic": t.cyclic,
        "aerial": t.aerial,
        "cycle_offset": list(t.cycle_offset),
        "frames": session.fixed_frames,
        "editing_time_s": round(session.editing_time_s, 1),
        "keyframes": [k.to_dict() for k in kfs],
    }


def session_from_dict(cls, d: dict, source: str = "<session>"):
    """A ``cls`` (KeyframeSession) from :func:`session_to_dict` data.

    Raises:
        ValueError: not a session file, or a malformed one (naming ``source``).
    """
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise ValueError(f"{source} is not a keyframe session file (format {FORMAT!r})")
    try:
        duration, note = _opened_duration(d["duration_s"])
        session = cls(
            d["robot"],
            duration_s=duration,
            cyclic=d["cyclic"],
            aerial=d["aerial"],
            cycle_offset=d["cycle_offset"],
            keyframes=[Keyframe.from_dict(k) for k in d["keyframes"]],
            frames=d.get("frames"),
            skill=d.get("skill", DEFAULT_SKILL),
            editing_time_s=d.get("editing_time_s", 0.0),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(
            f"{source}: malformed keyframe session ({type(exc).__name__}: {exc})"
        ) from None
    session.open_note = "; ".join(n for n in (note, session.open_note) if n) or None
    return session


def _opened_duration(duration: object) -> tuple[object, str | None]:
    """A file's duration, raised to ``MIN_DURATION_S`` (with a note) when it is positive but
    shorter; other values are left for the session to refuse."""
    try:
        d = float(duration)
    except (TypeError, ValueError):
        return duration, None
    if not 0.0 < d < MIN_DURATION_S:
        return duration, None
    return MIN_DURATION_S, (
        f"the duration {d:g} s is under the shortest reference ({MIN_DURATION_S:g} s), so no "
        f"reference could be made of it; opened as {MIN_DURATION_S:g} s (set the duration you "
        "want)"
    )


def read_session(cls, path: str | Path):
    """Read a session file."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path} is not valid JSON ({exc})") from None
    return session_from_dict(cls, data, str(path))


def write_session(session, path: str | Path) -> Path:
    """Write ``session`` to ``path`` atomically (temporary file, fsync, rename)."""
    return write_json_atomic(path, session_to_dict(session), indent=None)
