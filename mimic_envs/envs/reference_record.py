"""Which reference a run trained on: recorded in its ``policy.json``, checked when it is used.

An env id names a skill, not a motion: a user reference saved under a built-in's name shadows
it, and a ``Custom`` id takes any file. A policy trained on one motion and evaluated (or
distilled) on another gets figures that compare it with the wrong motion, so the trainers
record :func:`reference_record` and ``mimic eval`` / ``mimic distill`` warn with
:func:`reference_change` when the env's reference is no longer the one recorded.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from typing import Any

from mimic_envs.references import Reference
from mimic_envs.references.npz_file import read_npz

__all__ = ["reference_change", "reference_of", "reference_record", "training_reference"]


def reference_of(env_id: str, env_kwargs: Mapping[str, Any] | None = None) -> Reference:
    """The reference ``gym.make(env_id, **env_kwargs)`` tracks (without making the env)."""
    import gymnasium as gym

    from mimic_envs.envs.imitation_env import _resolve_reference

    kwargs = {**gym.spec(env_id.split(":")[-1]).kwargs, **dict(env_kwargs or {})}
    return _resolve_reference(kwargs.get("robot"), kwargs.get("skill"), kwargs.get("reference"))


def reference_record(env_id: str, env_kwargs: Mapping[str, Any] | None = None) -> dict | None:
    """``{"robot", "skill", "fingerprint", "file"}`` of the reference of ``env_id`` with
    ``env_kwargs`` (None when it cannot be resolved: the run's own errors say why)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ref = reference_of(env_id, env_kwargs)
    except Exception:
        return None
    return {"robot": ref.robot, "skill": ref.skill, "fingerprint": ref.fingerprint,
            "file": str(ref.source)}  # fmt: skip


def reference_change(recorded: Mapping[str, Any] | None, current: Reference) -> str | None:
    """One line saying that ``current`` is not the reference ``recorded`` (a
    :func:`reference_record`), or None when it is (or nothing was recorded). A rebuilt file
    (the same robot, skill and file, another fingerprint) is told apart from another motion."""
    what = _difference(recorded, current)
    if what is None:
        return None
    line, rebuilt = what
    motion = "a motion it did not train on, however close" if rebuilt else "a motion it never saw"
    return f"{line}: its figures compare the policy with {motion}"


def _difference(recorded: Mapping[str, Any] | None, current: Reference) -> tuple[str, bool] | None:
    """What :func:`reference_change` says before its consequence, and whether the recorded
    file was rebuilt (the same robot, skill and file); None: the same reference."""
    if not recorded or recorded.get("fingerprint") in (None, current.fingerprint):
        return None
    old, new = recorded.get("fingerprint"), current.fingerprint
    trained = (
        f"the policy was trained on reference {recorded.get('robot')} {recorded.get('skill')} "
        f"{old} ({recorded.get('file')})"
    )
    same = (recorded.get("robot"), recorded.get("skill"), recorded.get("file"))
    if same == (current.robot, current.skill, str(current.source)):
        return f"{trained}; that file has changed since training (fingerprint {old} -> {new})", True
    return (
        f"{trained}; this env tracks {current.robot} {current.skill} {new} ({current.source}), "
        "another motion",
        False,
    )


def training_reference(info: dict[str, Any], current: Any) -> tuple[dict[str, Any], Any]:
    """The reference record of a run (its ``policy.json``'s ``reference``; the env's
    ``current`` one for a run that records none) and the reference to write beside the
    model: ``current`` when it is the recorded one, else the recorded file when it still holds
    that motion, else ``current`` with a :class:`UserWarning` (the export then describes
    another motion than the policy learnt)."""
    recorded = info.get("reference")
    if not recorded:
        return {"robot": current.robot, "skill": current.skill,
                "fingerprint": current.fingerprint, "file": str(current.source),
                "recorded": "at export (the run records none)"}, current  # fmt: skip
    what = _difference(recorded, current)
    if what is None:
        return dict(recorded), current
    try:
        kept = read_npz(recorded["file"])
    except (OSError, ValueError, KeyError, TypeError):
        kept = None
    if kept is not None and kept.fingerprint == recorded.get("fingerprint"):
        return dict(recorded), kept
    line, rebuilt = what
    tail = (
        ", so the export writes the file as it is now, a motion the policy did not train on, "
        "however close"
        if rebuilt
        else "; that file no longer holds it, so the export writes the env's reference, a motion "
        "the policy never saw"
    )
    warnings.warn(line + tail, UserWarning, stacklevel=3)
    return dict(recorded), current
