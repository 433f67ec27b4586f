"""torchrl environments over the Mimic envs: the batched env, and the old per-robot path.

:func:`make_batched_env` is torchrl's own ``GymWrapper`` around ``gym.make_vec`` (all robots
in one :class:`~mimic_envs.envs.MimicVecEnv`, one process); :func:`make_env_fn` builds the old
path, one ``gym.make`` env per robot (a ``SerialEnv`` of them), picklable as a
``functools.partial`` so that a ``ParallelEnv`` or a distributed collector's workers build it
themselves.

torchrl keeps only fixed-shape info entries, so both wrap the env to put the reward terms and
tracking errors of ``info`` into one float32 vector, ``info["mimic_metrics"]``, in
:func:`metric_names` order: the terms the env reports (:func:`reward_term_names`: the Mimic
envs' :data:`~mimic_envs.envs.rewards.TERM_NAMES`, :data:`METRIC_NAMES`; a Eureka env's reward
program's components), then the tracking errors. :func:`make_training_env` builds the env of
each ``vec_env`` with those names; :class:`EpisodeCounter` turns collector batches into the
logged scalars.
"""

from __future__ import annotations

import functools
import logging
import math
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from mimic_envs.envs.rewards import TERM_NAMES, TRACKING_ERRORS
from mimic_envs.trainers.run_folder import env_make_id

__all__ = ["METRIC_NAMES", "EpisodeCounter", "MimicMetricsInfo", "QuietTorchRL",
           "VecMetricsInfo", "env_term_names", "make_batched_env", "make_env_fn",
           "make_training_env", "metric_names", "reward_term_names"]  # fmt: skip


def metric_names(term_names: Sequence[str] = TERM_NAMES) -> tuple[str, ...]:
    """TensorBoard names of the entries of ``info["mimic_metrics"]``, in order, for an env
    reporting the reward terms ``term_names``: ``reward/<term>``, then ``err/<E_*>``."""
    return tuple(f"reward/{n}" for n in term_names) + tuple(f"err/{n}" for n in TRACKING_ERRORS)


METRIC_NAMES: tuple[str, ...] = metric_names()
"""The Mimic envs' :func:`metric_names` (reward terms :data:`~mimic_envs.envs.rewards.
TERM_NAMES`)."""


def reward_term_names(env: Any) -> tuple[str, ...]:
    """The names of ``info["reward_terms"]`` of a gym env or vector env: its reward program's
    components (``reward_components``: the Eureka envs), else the Mimic envs' ``TERM_NAMES``."""
    names = getattr(env.unwrapped, "reward_components", None)
    return TERM_NAMES if names is None else tuple(names)


def env_term_names(env_id: str, env_kwargs: dict[str, Any]) -> tuple[str, ...]:
    """:func:`reward_term_names` of one ``gym.make(env_id, **env_kwargs)``, built (and
    closed) to ask: the per-robot paths build their envs in worker processes."""
    env = gym.make(env_make_id(env_id), **env_kwargs)
    try:
        return reward_term_names(env)
    finally:
        env.close()


QUIET_MESSAGES: tuple[str, ...] = (
    # GymWrapper of a vector env registers its own reader of the final observations, with no
    # spec (nothing lets a caller pass one), so it probes the env and says so, then checks
    # the specs; the replay buffer says when it allocates its storage
    "The info_dict_reader does not have specs",
    "check_env_specs succeeded",
    "Initialized LazyTensorStorage",
)
"""Starts of the INFO messages of torchrl's logger that :class:`QuietTorchRL` drops."""


class QuietTorchRL(logging.Filter):
    """Drops torchrl's INFO lines of :data:`QUIET_MESSAGES` (printed to stdout, over the
    progress bar) while attached to the ``torchrl`` logger: ``with QuietTorchRL(): ...`` or
    :meth:`attach` / :meth:`detach`. Other torchrl messages, and every warning, pass; the
    logger's level and handlers stay as the user set them."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not (
            record.levelno == logging.INFO and record.getMessage().startswith(QUIET_MESSAGES)
        )

    def attach(self) -> QuietTorchRL:
        logging.getLogger("torchrl").addFilter(self)
        return self

    def detach(self) -> None:
        logging.getLogger("torchrl").removeFilter(self)

    def __enter__(self) -> QuietTorchRL:
        return self.attach()

    def __exit__(self, *exc: object) -> None:
        self.detach()


def _flat(info: dict[str, Any], term_names: Sequence[str], missing: Any = np.nan) -> list[Any]:
    """``info``'s reward terms ``term_names`` then its tracking errors (``missing``: one the
    env did not report)."""
    terms, errors = info["reward_terms"], info["tracking_errors"]
    return [terms.get(n, missing) for n in term_names] + [
        errors.get(n, missing) for n in TRACKING_ERRORS
    ]


class MimicMetricsInfo(gym.Wrapper):
    """Adds ``info["mimic_metrics"]``: reward terms then tracking errors as one float32 vector.

    torchrl keeps only fixed-shape info entries (read by an info-dict reader), so the two
    nested dicts of :class:`~mimic_envs.envs.MimicEnv` are flattened in :attr:`metric_names`
    order: ``term_names`` (default the env's own, :func:`reward_term_names`). Reset has no
    terms: NaN, which the statistics skip.
    """

    def __init__(self, env: gym.Env, term_names: Sequence[str] | None = None) -> None:
        super().__init__(env)
        self.term_names = reward_term_names(env) if term_names is None else tuple(term_names)
        self.metric_names = metric_names(self.term_names)

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        info["mimic_metrics"] = np.full(len(self.metric_names), np.nan, dtype=np.float32)
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        values = _flat(info, self.term_names)
        info["mimic_metrics"] = np.asarray(values, dtype=np.float32)
        return obs, reward, terminated, truncated, info


def make_env_fn(
    env_id: str,
    env_kwargs: dict[str, Any],
    n: int = 1,
    term_names: Sequence[str] | None = None,
) -> Any:
    """One torchrl env (``n == 1``) or a ``SerialEnv`` of ``n``; picklable as a partial.
    ``term_names``: the reward terms of its ``mimic_metrics`` (default: the env's own)."""
    from torchrl.data import Unbounded
    from torchrl.envs import GymWrapper, SerialEnv
    from torchrl.envs.gym_like import default_info_dict_reader

    if n > 1:
        return SerialEnv(n, functools.partial(make_env_fn, env_id, env_kwargs, 1, term_names))
    make_id = env_make_id(env_id)
    # gym.make + GymWrapper (not GymEnv(id, **kwargs)): GymEnv reads some keyword names
    # itself, while the env's overrides must all reach MimicEnv.
    metrics = MimicMetricsInfo(gym.make(make_id, **env_kwargs), term_names)
    env = GymWrapper(metrics)
    size = len(metrics.metric_names)
    spec = {"mimic_metrics": Unbounded(shape=(size,), dtype=torch.float32)}
    env.set_info_dict_reader(default_info_dict_reader(["mimic_metrics"], spec=spec))
    return env


class VecMetricsInfo(gym.vector.VectorWrapper):
    """:class:`MimicMetricsInfo` for a vector env: ``info["mimic_metrics"]`` of shape (N, M),
    in :attr:`metric_names` order (the vector env's own reward terms)."""

    def __init__(self, env: gym.vector.VectorEnv) -> None:
        super().__init__(env)
        self.term_names = reward_term_names(env)
        self.metric_names = metric_names(self.term_names)

    @property
    def autoreset_mode(self) -> Any:
        return self.env.autoreset_mode

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, _ = self.env.reset(**kwargs)
        size = len(self.metric_names)
        return obs, {"mimic_metrics": np.full((self.num_envs, size), np.nan, np.float32)}

    def step(self, actions: Any) -> tuple[Any, Any, Any, Any, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(actions)
        cols = _flat(info, self.term_names, np.full(self.num_envs, np.nan))
        # torchrl reads fixed-shape entries only (and the final observations of SAME_STEP
        # autoreset): the nested dicts and the object array of reasons stay out
        out = {"mimic_metrics": np.stack(cols, axis=1).astype(np.float32)}
        if "final_obs" in info:
            # torchrl swaps in each info key's final_info value on the robots that finished
            # (a missing key reads as zeros): the finished step's own metrics
            out["final_obs"], out["_final_obs"] = info["final_obs"], info["_final_obs"]
            out["final_info"] = {"mimic_metrics": out["mimic_metrics"].copy()}
        return obs, reward, terminated, truncated, out


def make_batched_env(
    env_id: str,
    env_kwargs: dict[str, Any],
    n: int,
    num_threads: int | None = None,
    backend: str = "mujoco",
    device: str = "cpu",
) -> Any:
    """torchrl's ``GymWrapper`` around ``gym.make_vec(env_id, num_envs=n)`` (one process);
    with ``backend="warp"`` the env lives on ``device``."""
    from torchrl.data import Unbounded
    from torchrl.envs import GymWrapper
    from torchrl.envs.gym_like import default_info_dict_reader

    make_id = env_make_id(env_id)
    # the CPU backend is the default: named only for another, so that an env without a
    # backend argument (the Eureka envs) builds too
    where = (
        {"num_threads": num_threads}
        if backend == "mujoco"
        else {"backend": backend, "device": device}
    )
    venv = gym.make_vec(make_id, num_envs=n, vectorization_mode="vector_entry_point",
                        **where, **env_kwargs)  # fmt: skip
    on_device = {"device": device} if backend == "warp" else {}
    metrics = VecMetricsInfo(venv)
    with QuietTorchRL():  # its reader of the final observations comes without a spec
        env = GymWrapper(metrics, **on_device)
    size = len(metrics.metric_names)
    spec = {"mimic_metrics": Unbounded(shape=(n, size), dtype=torch.float32)}
    env.set_info_dict_reader(default_info_dict_reader(["mimic_metrics"], spec=spec))
    return env


def make_training_env(
    env_id: str,
    env_kwargs: dict[str, Any],
    vec_env: str,
    num_envs: int,
    *,
    num_workers: int = 1,
    num_threads: int | None = None,
    backend: str = "mujoco",
    device: str = "cpu",
) -> tuple[Any, tuple[str, ...]]:
    """The torchrl env of ``num_envs`` robots for ``vec_env`` and the :func:`metric_names` of
    its ``mimic_metrics``.

    ``"batched"``: :func:`make_batched_env`; ``"serial"``: a ``SerialEnv`` of
    :func:`make_env_fn` envs; ``"subproc"``: a ``ParallelEnv`` of ``num_workers`` workers,
    each stepping a ``SerialEnv`` of ``num_envs / num_workers`` (the per-robot paths ask one
    env built here for its reward terms, :func:`env_term_names`, so every worker reports
    the same ones).
    """
    if vec_env == "batched":
        env = make_batched_env(env_id, env_kwargs, num_envs, num_threads, backend, device)
        return env, env.metric_names  # VecMetricsInfo's (GymWrapper passes attributes on)
    terms = env_term_names(env_id, env_kwargs)
    if vec_env != "subproc":
        return make_env_fn(env_id, env_kwargs, num_envs, terms), metric_names(terms)
    from torchrl.envs import ParallelEnv

    env_fn = functools.partial(make_env_fn, env_id, env_kwargs, num_envs // num_workers, terms)
    # use_buffers=False: with shared buffers the main process spin-waits on the workers,
    # stealing a core from them (and from the learner) on a small machine.
    env = ParallelEnv(num_workers, env_fn, num_threads=1, use_buffers=False)
    return env, metric_names(terms)


class EpisodeCounter:
    """Per-batch scalars of collector batches: episode returns and lengths (carried across
    batches), step reward, and the means of ``mimic_metrics`` named ``names`` (default the
    Mimic envs', :data:`METRIC_NAMES`; the sb3-ppo names, see
    :mod:`~mimic_envs.trainers.rollout_stats`)."""

    def __init__(self, names: Sequence[str] = METRIC_NAMES) -> None:
        self.names = tuple(names)
        self._ret: torch.Tensor | None = None
        self._len: torch.Tensor | None = None

    def update(self, batch: Any) -> dict[str, float]:
        """Scalars of one batch of shape (*env batch, time)."""
        nxt = batch["next"]
        reward = nxt["reward"].reshape(-1, batch.shape[-1])  # (robots, time)
        done = nxt["done"].reshape(-1, batch.shape[-1])
        if self._ret is None or self._ret.shape[0] != reward.shape[0]:
            self._ret = torch.zeros(reward.shape[0])
            self._len = torch.zeros(reward.shape[0])
        returns, lengths = [], []
        for t in range(reward.shape[1]):
            self._ret += reward[:, t]
            self._len += 1
            ended = done[:, t]
            if ended.any():
                returns.append(self._ret[ended])
                lengths.append(self._len[ended])
                self._ret[ended] = 0.0
                self._len[ended] = 0.0
        out = {"charts/step_reward": float(reward.mean())}
        if returns:
            out["charts/episode_reward"] = float(torch.cat(returns).mean())
            out["charts/episode_length"] = float(torch.cat(lengths).mean())
        metrics = nxt["mimic_metrics"].reshape(-1, len(self.names))
        means = torch.nanmean(metrics, 0)  # NaN: reset rows and diverged steps' errors
        for name, value in zip(self.names, means.tolist(), strict=True):
            if math.isfinite(value):
                out[name] = value
        # the imitation terms (reward_*, as sb3-ppo sums them): none of a reward program's
        imitation = [v for k, v in out.items() if k.startswith("reward/reward_")]
        if imitation:
            out["charts/imitation_reward"] = sum(imitation)
        return out
