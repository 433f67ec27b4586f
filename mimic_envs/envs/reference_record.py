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

__all__ = ["reference_change", "reference_of", "reference_record"]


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
    :func:`reference_record`), or None when it is (or nothing was recorded)."""
    if not recorded or recorded.get("fingerprint") in (None, current.fingerprint):
        return None
    return (
        f"the policy was trained on reference {recorded.get('robot')} {recorded.get('skill')} "
        f"{recorded.get('fingerprint')} ({recorded.get('file')}); this env tracks "
        f"{current.robot} {current.skill} {current.fingerprint} ({current.source}), another "
        "motion: its figures compare the policy with a motion it never saw"
    )
