"""Trainer plug-ins: find them by name, train, and load the policies they write.

>>> from mimic_envs import trainers
>>> sorted(trainers.available_trainers())           # doctest: +SKIP
['dagger', 'sb3-ppo', 'torchrl-ppo']
>>> trainer = trainers.get_trainer("sb3-ppo")       # doctest: +SKIP
>>> policy = trainers.load_policy("runs/trot/policy")  # doctest: +SKIP

Trainers are discovered through the entry-point group ``mimic_envs.trainers`` (the built-ins
declare theirs in this project's ``pyproject.toml``; see :mod:`mimic_envs.trainers.base` for
how a third-party package adds one).
"""

from __future__ import annotations

import importlib
from importlib import metadata
from pathlib import Path

from mimic_envs.trainers.base import (
    Policy,
    Trainer,
    TrainResult,
    apply_overrides,
    check_observation_version,
    policy_folder,
    prepare_run_folder,
    read_config_file,
    read_policy_info,
)

ENTRY_POINT_GROUP = "mimic_envs.trainers"

# Used when the package metadata is not installed (running from a source tree).
_BUILTIN = {
    "sb3-ppo": "mimic_envs.trainers.sb3_ppo:SB3PPOTrainer",
    "torchrl-ppo": "mimic_envs.trainers.torchrl_ppo:TorchRLPPOTrainer",
    "dagger": "mimic_envs.trainers.dagger:DAggerTrainer",
}

__all__ = [
    "ENTRY_POINT_GROUP",
    "Policy",
    "TrainResult",
    "Trainer",
    "apply_overrides",
    "available_trainers",
    "get_trainer",
    "load_policy",
    "policy_folder",
    "prepare_run_folder",
    "read_config_file",
    "read_policy_info",
]


def available_trainers() -> dict[str, str]:
    """Map of trainer name -> ``module:Class`` for every installed trainer plug-in."""
    found = dict(_BUILTIN)
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        found[ep.name] = ep.value
    return found


def get_trainer(name: str) -> Trainer:
    """Instantiate the trainer plug-in called ``name``.

    Raises:
        LookupError: no such trainer (the message lists the installed ones).
        ImportError: the trainer's RL library is missing (the message names the extra).
    """
    table = available_trainers()
    if name not in table:
        raise LookupError(
            f"unknown trainer {name!r}; installed: {', '.join(sorted(table))}. A package adds "
            f"one with an entry point in the group '{ENTRY_POINT_GROUP}'"
        )
    module_name, _, attr = table[name].partition(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name and exc.name.split(".")[0] in {
            "torch",
            "stable_baselines3",
            "torchrl",
            "tensordict",
        }:
            from mimic_envs.extras import TRAIN_INSTALL

            raise ImportError(
                f"trainer {name!r} needs {exc.name}, which is not installed; run `{TRAIN_INSTALL}`"
            ) from None
        raise
    cls = getattr(module, attr)
    trainer = cls()
    if not isinstance(trainer, Trainer):
        raise TypeError(f"entry point {table[name]} is not a mimic_envs.trainers.Trainer subclass")
    return trainer


def load_policy(policy_dir: str | Path) -> Policy:
    """Load a trained policy from its folder (or the run folder above it), whatever trainer."""
    folder = policy_folder(policy_dir)
    info = read_policy_info(folder)
    check_observation_version(info, folder)
    return get_trainer(info["trainer"]).load_policy(folder)
