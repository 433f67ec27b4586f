"""The policy of the torch trainers (``torchrl-ppo``, ``dagger``): one file format, one loader.

A policy is ``normalize -> MLP -> head``, saved as one ``torch.save`` dict beside
``policy.json`` (whose ``"weights"`` names the file)::

    state_dict, obs_dim, act_dim, hidden_sizes    the build_mlp network (ELU)
    obs_loc, obs_scale, obs_clip                  x = clip((obs - loc) / scale, +-clip)
    head                                          "tanh": the net gives (loc, scale) halves and
                                                  the action is low + (high - low) (tanh(loc)
                                                  + 1) / 2 (TanhNormal's mean pushed through
                                                  its squashing); "clip": the net's output
                                                  clipped to [-1, 1]
    action_low, action_high                       the action box of the "tanh" head

Loading needs torch only (no torchrl).

Two guards every torch trainer's ``train()`` uses: :func:`keep_torch_settings` (the caller's
torch settings and global random generator states come back after the run) and
:func:`check_update` (an update that left non-finite losses or weights stops the run before
anything of it is saved).
"""

from __future__ import annotations

import contextlib
import math
import pickle
import random
import zipfile
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from mimic_envs.trainers.base import (
    POLICY_FILE,
    corrupt_file_error,
    read_policy_info,
    write_policy_info,
)
from mimic_envs.trainers.networks import build_mlp

__all__ = ["HEADS", "TorchMLPPolicy", "TrainingDiverged", "check_update", "keep_torch_settings",
           "load_torch_policy", "policy_weights", "save_torch_policy"]  # fmt: skip

HEADS = ("tanh", "clip")
_LEGACY_WEIGHTS = ("actor.pt", "student.pt")  # folders written before policy.json named it
_LOAD_ERRORS = (RuntimeError, EOFError, OSError, pickle.UnpicklingError, zipfile.BadZipFile,
                ValueError, KeyError, TypeError, AttributeError, IndexError)  # fmt: skip
"""What torch.load and the network build raise on a truncated, garbage or foreign file."""


class TorchMLPPolicy:
    """A torch trainer's policy: deterministic actions for one observation or a batch.

    Attributes (read by :mod:`mimic_envs.export`): ``net``, ``obs_loc``, ``obs_scale``,
    ``obs_clip``, ``head``, ``act_dim``, ``action_low``, ``action_high``; ``env_kwargs``: the
    env keyword arguments recorded at training (``policy.json``; ``obs_mode`` among them).
    """

    def __init__(
        self,
        weights: dict[str, Any],
        env_id: str,
        obs_mode: str,
        env_kwargs: dict[str, Any] | None = None,
    ) -> None:
        self.env_id, self.obs_mode = env_id, obs_mode
        self.env_kwargs: dict[str, Any] = {"obs_mode": obs_mode, **(env_kwargs or {})}
        self.act_dim = int(weights["act_dim"])
        self.head = weights.get("head") or ("tanh" if "action_low" in weights else "clip")
        if self.head not in HEADS:
            raise ValueError(f"unknown policy head {self.head!r}; known: {', '.join(HEADS)}")
        n_out = 2 * self.act_dim if self.head == "tanh" else self.act_dim
        self.net = build_mlp(int(weights["obs_dim"]), tuple(weights["hidden_sizes"]), n_out)
        self.net.load_state_dict(weights["state_dict"])
        self.net.eval()
        # older dagger files called the normalizer obs_mean / obs_std
        self.obs_loc = weights.get("obs_loc", weights.get("obs_mean"))
        self.obs_scale = weights.get("obs_scale", weights.get("obs_std"))
        self.obs_clip = float(weights["obs_clip"])
        self.action_low = weights.get("action_low", -torch.ones(self.act_dim))
        self.action_high = weights.get("action_high", torch.ones(self.act_dim))

    @torch.no_grad()
    def act(self, obs: Any) -> np.ndarray:
        """Action for one observation ``(obs_dim,)`` or a batch ``(B, obs_dim)``."""
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32))
        x = ((x - self.obs_loc) / self.obs_scale).clamp(-self.obs_clip, self.obs_clip)
        out = self.net(x)
        if self.head == "clip":
            return out.clamp(-1.0, 1.0).numpy()
        loc = out[..., : self.act_dim]  # NormalParamExtractor: loc first, scale second
        span = self.action_high - self.action_low
        return (self.action_low + span * (torch.tanh(loc) + 1.0) / 2.0).numpy()


def policy_weights(
    net: nn.Sequential,
    *,
    head: str,
    obs_loc: torch.Tensor,
    obs_scale: torch.Tensor,
    obs_clip: float,
    hidden_sizes: tuple[int, ...],
    action_low: torch.Tensor | None = None,
    action_high: torch.Tensor | None = None,
) -> dict[str, Any]:
    """The weights file's dict (see the module docstring), tensors on the CPU."""
    if head not in HEADS:
        raise ValueError(f"unknown policy head {head!r}; known: {', '.join(HEADS)}")
    weights: dict[str, Any] = {
        "state_dict": {k: v.detach().cpu() for k, v in net.state_dict().items()},
        "obs_dim": net[0].in_features,
        "act_dim": net[-1].out_features // (2 if head == "tanh" else 1),
        "hidden_sizes": list(hidden_sizes),
        "head": head,
        "obs_loc": obs_loc.detach().cpu(),
        "obs_scale": obs_scale.detach().cpu(),
        "obs_clip": float(obs_clip),
    }
    if action_low is not None and action_high is not None:
        weights["action_low"], weights["action_high"] = action_low.cpu(), action_high.cpu()
    return weights


def save_torch_policy(
    policy_dir: Path,
    weights_file: str,
    weights: dict[str, Any],
    *,
    trainer: str,
    env_id: str,
    obs_mode: str,
    **info: Any,
) -> None:
    """Write ``policy_dir/weights_file`` (:func:`policy_weights`) and ``policy.json`` (``info``:
    more of its fields)."""
    policy_dir.mkdir(parents=True, exist_ok=True)
    torch.save(weights, policy_dir / weights_file)
    arch = {k: weights[k] for k in ("obs_dim", "act_dim", "hidden_sizes", "head")}
    write_policy_info(policy_dir, trainer, env_id, obs_mode, weights=weights_file,
                      architecture={**arch, "activation": "elu"}, **info)  # fmt: skip


def load_torch_policy(policy_dir: str | Path) -> TorchMLPPolicy:
    """Load the policy of a torch trainer from its folder (or the run folder above it).

    Raises:
        FileNotFoundError: no ``policy.json`` or no weights file.
        ValueError: ``policy.json`` or the weights file is truncated, garbage or not a
            policy of this format (one line naming the file).
    """
    from mimic_envs.trainers.base import policy_folder

    folder = policy_folder(policy_dir)
    info = read_policy_info(folder)
    name = info.get("weights") or next((n for n in _LEGACY_WEIGHTS if (folder / n).is_file()), None)
    if name is None or not (folder / name).is_file():
        raise FileNotFoundError(
            f"{folder} has a {POLICY_FILE} but no weights file "
            f"({name or ' or '.join(_LEGACY_WEIGHTS)}); copy the whole policy/ folder of the run"
        )
    path = folder / name
    try:
        weights = torch.load(path, map_location="cpu", weights_only=True)
        return TorchMLPPolicy(weights, info.get("env_id", ""), info["obs_mode"],
                              info.get("env_kwargs"))  # fmt: skip
    except _LOAD_ERRORS as exc:
        raise corrupt_file_error(path, exc) from None


@contextlib.contextmanager
def keep_torch_settings() -> Iterator[None]:
    """Restore, on every exit of the block, the process-wide state a trainer changes for its
    run: the intra-op thread count (``torch_threads``), the default argument validation of
    ``torch.distributions``, and the states of the global random generators that
    :func:`~mimic_envs.trainers.run_seeds.seed_everything` seeds (Python's ``random``,
    numpy's ``np.random``, torch's CPU generator and, where CUDA is initialized, its
    generators). Also a decorator (``@keep_torch_settings()``), as the trainers' ``train``
    methods use it, so that a library caller's settings and random streams are the same
    after ``train()`` as before, whether it finished, failed or was interrupted."""
    threads = torch.get_num_threads()
    validate = torch.distributions.Distribution._validate_args
    random_states = _global_random_states()
    try:
        yield
    finally:
        torch.set_num_threads(threads)
        torch.distributions.Distribution.set_default_validate_args(validate)
        _set_global_random_states(random_states)


def _global_random_states() -> dict[str, Any]:
    """The states of Python's, numpy's and torch's global generators."""
    states: dict[str, Any] = {
        "random": random.getstate(),
        "numpy": np.random.get_state(),
        "torch": torch.get_rng_state(),
    }
    if torch.cuda.is_initialized():
        states["cuda"] = torch.cuda.get_rng_state_all()
    return states


def _set_global_random_states(states: dict[str, Any]) -> None:
    random.setstate(states["random"])
    np.random.set_state(states["numpy"])
    torch.set_rng_state(states["torch"])
    if "cuda" in states:
        torch.cuda.set_rng_state_all(states["cuda"])


_HINT = "lower learning_rate or max_grad_norm"
"""What a diverged PPO run should change."""


class TrainingDiverged(ValueError):
    """An update left a non-finite loss or weight: the run stopped before saving that update
    (its last checkpoint, if any, is the latest). The message is the one line to print."""


def update_problem(losses: Mapping[str, float], networks: Iterable[tuple[str, nn.Module]]) -> str:
    """What is not finite after an update: ``"policy_loss nan"`` (the first non-finite of
    ``losses``), else ``"non-finite weights in the critic"`` (the first of the named
    ``networks`` with a non-finite parameter); ``""`` when everything is finite."""
    for name, value in losses.items():
        if not math.isfinite(value):
            return f"{name} {value}"
    for name, net in networks:
        if not all(bool(torch.isfinite(p).all()) for p in net.parameters()):
            return f"non-finite weights in the {name}"
    return ""


def diverged_error(
    trainer: str, update: int, env_steps: int, problem: str, hint: str = _HINT
) -> TrainingDiverged:
    """The one-line :class:`TrainingDiverged` of ``trainer``'s ``update`` (1-based, counted
    from the start of this ``train()`` call) after ``env_steps``."""
    return TrainingDiverged(f"{trainer} update {update} (at {env_steps} env steps) diverged "
                            f"({problem}); {hint}")  # fmt: skip


def check_update(
    trainer: str,
    update: int,
    env_steps: int,
    losses: Mapping[str, float],
    networks: Iterable[tuple[str, nn.Module]],
    hint: str = _HINT,
) -> None:
    """Raise :func:`diverged_error` when an update left a non-finite loss or weight
    (:func:`update_problem`); call it after each update, before saving anything of it."""
    problem = update_problem(losses, networks)
    if problem:
        raise diverged_error(trainer, update, env_steps, problem, hint)
