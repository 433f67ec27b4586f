"""Checks at the door of ``mimic eval``: the policy folder exists, and the policy fits the env.

A policy trained on one env and evaluated on another fails deep inside numpy (``operands
could not be broadcast together with shapes (203,) (191,)``). Here the policy's own record
(``policy.json``, else the run's ``config.json``) is read before anything is loaded, and the
robot, observation mode and observation / action sizes are compared with the env's, so the
user gets one line naming the env the policy was trained on.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np


class PolicyMismatchError(ValueError):
    """The policy was trained for another robot, observation mode or observation size."""


def _robot_of(env_id: str, kwargs: dict[str, Any] | None = None) -> str | None:
    """The robot of a Mimic env id (from its registration, else from the id itself)."""
    import gymnasium as gym

    from mimic_envs.robots import normalize_name

    short = env_id.split(":")[-1]
    spec_kwargs = dict(kwargs or {})
    if short in gym.registry:
        spec_kwargs = {**gym.registry[short].kwargs, **spec_kwargs}
    if spec_kwargs.get("robot"):
        return normalize_name(spec_kwargs["robot"])
    m = re.match(r"(?:Mimic|Eureka)(Go2W?)-", short)
    return normalize_name(m.group(1)) if m else None


def policy_record(policy: Path) -> dict[str, Any]:
    """What the policy folder says about its training: ``policy.json`` plus the run config.

    Raises:
        FileNotFoundError: the folder does not exist, or holds no policy.
    """
    from mimic_envs.trainers import policy_folder, read_policy_info

    if not policy.exists():
        raise FileNotFoundError(
            f"policy folder not found: {policy}; pass the --out folder of `mimic train` "
            "(e.g. runs/trot) or its policy/ subfolder"
        )
    info = read_policy_info(policy)
    run_config = policy_folder(policy).parent / "config.json"
    if run_config.is_file():
        try:
            run = json.loads(run_config.read_text())
        except ValueError:  # not JSON, or not UTF-8 text: the policy's own record stands
            run = {}
        if not isinstance(run, dict):
            run = {}
        info.setdefault("env_id", run.get("env_id"))
        info.setdefault("env_kwargs", run.get("env_kwargs"))
    return info


def exported_model(policy: Path) -> tuple[Path, Path | None] | None:
    """The ONNX model and its description that ``--policy`` names, or None (a training run's
    policy): an ``.onnx`` file (its description: the one beside it), an export folder whose
    ``policy.json`` names a ``model_file``, or such a description file itself."""
    from mimic_envs.export import DESCRIPTION_FILE, described_model

    if policy.suffix.lower() == ".onnx" and policy.is_file():
        return policy, None
    desc = policy / DESCRIPTION_FILE if policy.is_dir() else policy
    named = described_model(desc) if desc.suffix == ".json" and desc.is_file() else None
    # model_file is relative to the description's folder (it may name ../other/model.onnx)
    return (desc.parent / named, desc) if isinstance(named, str) else None


def exported_record(policy: Any, where: Path) -> dict[str, Any]:
    """The description of a loaded :class:`~mimic_envs.onnx_policy.OnnxPolicy`, as
    :func:`policy_record` gives a run's record (env id, env arguments, trainer, reference).

    Raises:
        FileNotFoundError: the model has no description beside it.
    """
    if not policy.description:
        raise FileNotFoundError(
            f"no description beside {where} ({policy.description_path}); pass the folder "
            "`mimic export` wrote, with its policy.json"
        )
    return dict(policy.description)


def check_robot(
    info: dict[str, Any], env_id: str, policy: Path, use: str = "evaluate it on"
) -> None:
    """Refuse a policy trained for another robot (before loading any weights).

    ``use`` completes the fix, e.g. "evaluate it on" (eval) or "distil it on" (distill).
    """
    trained_on = info.get("env_id")
    if not trained_on:
        return
    kwargs = info.get("env_kwargs") or {}
    mine, theirs = _robot_of(trained_on, kwargs), _robot_of(env_id)
    if mine and theirs and mine != theirs:
        raise PolicyMismatchError(
            f"policy {policy} was trained on {trained_on} (robot {mine}); {env_id} is robot "
            f"{theirs}; {use} {trained_on} or train a policy for {env_id}"
        )


def warn_reference_change(info: dict[str, Any], reference: Any, policy: Path) -> None:
    """Print one warning line (stderr) when ``reference`` (the env's) is not the reference
    the policy recorded at training (a shadowed built-in, another ``reference=`` file)."""
    import sys

    from mimic_envs.envs.reference_record import reference_change

    change = reference_change(info.get("reference"), reference)
    if change:
        print(f"warning: {policy}: {change}", file=sys.stderr)


def check_fits(policy: Any, info: dict[str, Any], env: Any, env_id: str, where: Path) -> None:
    """Refuse a policy whose observation mode or sizes differ from the env's.

    ``env`` is built with the policy's observation mode and env arguments; one reset
    observation goes through ``policy.act`` to check both sizes whatever the trainer.
    """
    trained_on = info.get("env_id") or "another env"
    mode = (info.get("env_kwargs") or {}).get("obs_mode")
    if mode and mode != policy.obs_mode:
        raise PolicyMismatchError(
            f"policy {where} acts on {policy.obs_mode!r} observations but was trained with "
            f"obs_mode={mode!r} ({trained_on}); retrain it or fix its policy.json"
        )
    obs, _ = env.reset(seed=0)
    size = _size(obs)
    # the same env: its recorded arguments no longer give the sizes the network was built for
    same = trained_on.split(":")[-1] == env_id.split(":")[-1]
    fix = (
        "retrain it, or fix the env arguments in its policy.json"
        if same
        else f"evaluate it on {trained_on} or train a policy for {env_id}"
    )
    try:
        action = np.asarray(policy.act(obs))
    except (ValueError, RuntimeError) as exc:  # numpy broadcast / torch shape errors
        takes = _input_size(policy)
        network = f"; its network takes {takes} inputs" if takes is not None else ""
        raise PolicyMismatchError(
            f"policy {where} was trained on {trained_on} and does not take {env_id}'s "
            f"{policy.obs_mode} observations of size {size} ({type(exc).__name__}){network}; "
            f"{fix}"
        ) from None
    want = env.action_space.shape
    if action.shape != want:
        raise PolicyMismatchError(
            f"policy {where} was trained on {trained_on} and outputs actions of shape "
            f"{action.shape}; {env_id} takes {want}; {fix}"
        )


def _input_size(policy: Any) -> int | None:
    """The observation size a loaded policy's network takes (None: not known here)."""
    net = getattr(policy, "net", None)  # TorchMLPPolicy
    if net is not None and hasattr(net[0], "in_features"):
        return int(net[0].in_features)
    model = getattr(policy, "model", None)  # SB3Policy
    shape = getattr(getattr(model, "observation_space", None), "shape", None)
    if shape:
        return int(shape[-1])
    size = getattr(policy, "obs_dim", None)  # OnnxPolicy
    return int(size) if isinstance(size, int) else None


def _size(obs: Any) -> str:
    if isinstance(obs, dict):
        return ", ".join(f"{k} {np.shape(v)[-1]}" for k, v in obs.items())
    return str(np.shape(obs)[-1])
