"""What the subcommands share on their command lines: path flags and did-you-mean hints.

Standard library only, so that building the parser (``mimic --help``) imports nothing heavy.

* :func:`user_path` is the ``type=`` of every path flag: ``--out="~/x"`` (a ``~`` the shell
  did not expand, quoted or after ``=``) means the home folder, never a folder named ``~``.
* :func:`did_you_mean` is the one hint for a mistyped name (a subcommand, a flag, an env id,
  a trainer, a skill): ``did you mean Trot?``.
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Iterable
from pathlib import Path

__all__ = [
    "close_matches",
    "did_you_mean",
    "env_id_hint",
    "env_id_suggestions",
    "unknown_env_id",
    "user_path",
]


def user_path(text: str) -> Path:
    """A path flag's value as a :class:`~pathlib.Path`, with ``~`` and ``~user`` expanded."""
    return Path(text).expanduser()


def close_matches(word: str, names: Iterable[str], n: int = 3) -> list[str]:
    """Up to ``n`` of ``names`` close to ``word``: those equal to it but for case first, else
    difflib's close matches (only those about as close as the best)."""
    names = list(dict.fromkeys(names))
    same = [name for name in names if name.lower() == word.lower() and name != word]
    if same:
        return same[:n]
    lowered = {name.lower(): name for name in names}
    found = difflib.get_close_matches(word.lower(), list(lowered), n=n, cutoff=0.6)
    if not found:
        return []
    ratios = [difflib.SequenceMatcher(None, word.lower(), f).ratio() for f in found]
    return [lowered[f] for f, r in zip(found, ratios, strict=True) if r >= ratios[0] - 0.1]


def did_you_mean(word: str, names: Iterable[str]) -> str:
    """``"did you mean X?"`` (``"X or Y"``, ``"X, Y or Z"``) for the names close to ``word``
    (:func:`close_matches`); ``""`` when none is."""
    return _hint(close_matches(word, names))


def _hint(found: list[str]) -> str:
    if not found:
        return ""
    alternatives = found[0] if len(found) == 1 else f"{', '.join(found[:-1])} or {found[-1]}"
    return f"did you mean {alternatives}?"


_ENV_ID = re.compile(r"(?:\w+:)?(?P<robot>[A-Za-z0-9]+)-(?P<skill>\w+)-v\d+")


def env_id_suggestions(text: str, known: Iterable[str]) -> list[str]:
    """The env ids of ``known`` that ``text`` may have meant: every id of that skill when
    ``text`` is a skill name (``Trot`` -> ``MimicGo2-Trot-v0``, ``MimicGo2W-Trot-v0``; case
    aside), else the ids close to it, else the ids of the skills close to it."""
    known = sorted(known)
    text = text.split(":")[-1]
    skills: dict[str, list[str]] = {}
    for env in known:
        m = _ENV_ID.fullmatch(env)
        if m:
            skills.setdefault(m.group("skill"), []).append(env)
    same = [s for s in skills if s.lower() == text.lower()]
    if same:
        return [env for s in same for env in skills[s]]
    close = close_matches(text, known)
    if close:
        return close
    m = _ENV_ID.fullmatch(text)
    skill = m.group("skill") if m else text
    return [env for s in close_matches(skill, skills) for env in skills[s]]


def env_id_hint(text: str, known: Iterable[str]) -> str:
    """:func:`did_you_mean` for an env id (:func:`env_id_suggestions`); ``""`` for none."""
    return _hint(env_id_suggestions(text, known))


def unknown_env_id(env_id: str, known: Iterable[str]) -> LookupError:
    """The error for an env id that is not registered: the ids it may have meant
    (:func:`env_id_hint`), else every known one."""
    known = sorted(known)
    hint = env_id_hint(env_id, known)
    if hint:
        return LookupError(f"unknown env id {env_id!r}; {hint} (every env id: mimic list)")
    return LookupError(f"unknown env id {env_id!r}; known: {', '.join(known)}")
