"""Which observation mode a trainer's envs are made with, and one rule for the env arguments.

A trainer's config says what its policy sees (the PPO trainers' ``obs_mode``; ``dagger``'s
student always sees ``"student"``), and the trainer makes its envs with that ``obs_mode``. An
env argument (``mimic train --env-arg``, ``train(env_kwargs=...)``, the config's
``env_kwargs``) that asks for another mode, as ``obs_mode``, ``observation__mode``, an
``observation`` group or a ``config``'s observation group set to another mode than the default
(a whole env ``config=`` carries the default mode without asking for it), is refused with one
line naming both and the fix (:func:`refuse_other_obs_mode`): else the run would train on one
mode and record another, or silently ignore the argument. One that agrees is kept.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping
from typing import Any

from mimic_envs.envs.config import ObservationConfig

__all__ = [
    "POLICY_OBS_MODES",
    "check_policy_obs_mode",
    "ppo_env_kwargs",
    "refuse_other_obs_mode",
    "requested_obs_modes",
]

POLICY_OBS_MODES = ("teacher", "student")
"""The observation modes a policy acts on (``"dict"`` holds both, for ``dagger``'s rollouts)."""


def _mode_of(group: Any) -> Any:
    """The ``mode`` of an observation group given as a dict or an ``ObservationConfig``."""
    return group.get("mode") if isinstance(group, Mapping) else getattr(group, "mode", None)


def requested_obs_modes(env_kwargs: Mapping[str, Any]) -> list[tuple[str, Any]]:
    """``(key, mode)`` for each way ``env_kwargs`` asks for an observation mode: ``obs_mode``,
    ``observation__mode``, ``observation={"mode": ...}`` and ``config``'s observation group
    (a nested dict or a ``MimicEnvConfig``) when it is not the default mode; a None mode is no
    request."""
    found = [(key, env_kwargs.get(key)) for key in ("obs_mode", "observation__mode")]
    if "observation" in env_kwargs:
        found.append(("observation", _mode_of(env_kwargs["observation"])))
    config = env_kwargs.get("config")
    if isinstance(config, Mapping):
        group = config.get("observation")
    else:  # a MimicEnvConfig (or None)
        group = getattr(config, "observation", None)
    if group is not None and _mode_of(group) != ObservationConfig().mode:
        found.append(("config", _mode_of(group)))
    return [(key, mode) for key, mode in found if mode is not None]


def refuse_other_obs_mode(
    env_kwargs: Mapping[str, Any], accepted: Collection[str], owner: str, fix: str
) -> None:
    """Refuse an observation mode in ``env_kwargs`` that is not one of ``accepted``.

    Args:
        env_kwargs: the env arguments of the run (the caller's over the config's).
        accepted: the modes that agree with what the trainer makes its envs with.
        owner: what sets the mode, for the message (``"the trainer config's obs_mode
            'teacher'"``).
        fix: what to do instead; ``{mode}`` in it becomes the mode asked for.

    Raises:
        ValueError: one line naming the env argument, ``owner`` and ``fix``.
    """
    for key, mode in requested_obs_modes(env_kwargs):
        if mode not in accepted:
            given = f"{key}={mode!r}" if key != "config" else f"config observation mode {mode!r}"
            raise ValueError(
                f"env argument {given} (--env-arg / env_kwargs) contradicts {owner}: "
                + fix.format(mode=mode)
            )


def ppo_env_kwargs(config: Any, env_kwargs: Mapping[str, Any] | None) -> dict[str, Any]:
    """The env arguments a PPO trainer makes its envs with and records: the config's
    ``env_kwargs``, the caller's ``env_kwargs`` over them, and ``obs_mode`` =
    ``config.obs_mode``.

    Raises:
        ValueError: an env argument asks for another observation mode than ``config.obs_mode``
            (:func:`refuse_other_obs_mode`; the fix is ``--set obs_mode=...``).
    """
    merged = {**(getattr(config, "env_kwargs", None) or {}), **(env_kwargs or {})}
    refuse_other_obs_mode(
        merged,
        (config.obs_mode,),
        f"the trainer config's obs_mode {config.obs_mode!r}",
        "set the config's obs_mode instead, --set obs_mode={mode} "
        '(Python: make_config(env_id, {{"obs_mode": "{mode}"}}))',
    )
    return {**merged, "obs_mode": config.obs_mode}


def check_policy_obs_mode(trainer: str, obs_mode: str) -> None:
    """Refuse a PPO config's ``obs_mode`` that no policy acts on (``"dict"``, a typo).

    Raises:
        ValueError: one line: the modes ``trainer`` takes, and where ``"dict"`` belongs.
    """
    if obs_mode in POLICY_OBS_MODES:
        return
    hint = (
        ": 'dict' observations are what dagger rolls out with internally; to train a student "
        "from a teacher, run mimic distill ENV --teacher DIR (trainer dagger), which saves an "
        "obs_mode 'student' policy"
        if obs_mode == "dict"
        else ""
    )
    raise ValueError(
        f"obs_mode must be 'teacher' or 'student' for {trainer}, got {obs_mode!r}{hint}"
    )
