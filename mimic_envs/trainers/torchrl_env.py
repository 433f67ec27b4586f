"""torchrl environments over the Mimic envs: the batched env, and the old per-robot path.

:func:`make_batched_env` is torchrl's own ``GymWrapper`` around ``gym.make_vec`` (all robots
in one :class:`~mimic_envs.envs.MimicVecEnv`, one process); :func:`make_env_fn` builds the old
path, one ``gym.make`` env per robot (a ``SerialEnv`` of them), picklable as a
``functools.partial`` so that a ``ParallelEnv`` or a distributed collector's workers build it
themselves.

torchrl keeps only fixed-shape info entries, so both wrap the env to put the reward terms and
tracking errors of ``info`` into one float32 vector, ``info["mimic_metrics"]``, in
:data:`METRIC_NAMES` order.
"""

from __future__ import annotations

import functools
import logging
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from mimic_envs.envs.rewards import TERM_NAMES, TRACKING_ERRORS
from mimic_envs.trainers.run_folder import env_make_id

__all__ = ["METRIC_NAMES", "MimicMetricsInfo", "QuietTorchRL", "VecMetricsInfo",
           "make_batched_env", "make_env_fn"]  # fmt: skip

METRIC_NAMES: tuple[str, ...] = tuple(f"reward/{n}" for n in TERM_NAMES) + tuple(
    f"err/{n}" for n in TRACKING_ERRORS
)
"""TensorBoard names of the entries of ``info["mimic_metrics"]``, in order."""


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


class MimicMetricsInfo(gym.Wrapper):
    """Adds ``info["mimic_metrics"]``: reward terms then tracking errors as one float32 vector.

    torchrl keeps only fixed-shape info entries (read by an info-dict reader), so the two
    nested dicts of :class:`~mimic_envs.envs.MimicEnv` are flattened in :data:`METRIC_NAMES`
    order. Reset has no terms: NaN, which the statistics skip.
    """

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        info["mimic_metrics"] = np.full(len(METRIC_NAMES), np.nan, dtype=np.float32)
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        terms, errors = info["reward_terms"], info["tracking_errors"]
        values = [terms[n] for n in TERM_NAMES] + [errors[n] for n in TRACKING_ERRORS]
        info["mimic_metrics"] = np.asarray(values, dtype=np.float32)
        return obs, reward, terminated, truncated, info


def make_env_fn(env_id: str, env_kwargs: dict[str, Any], n: int = 1) -> Any:
    """One torchrl env (``n == 1``) or a ``SerialEnv`` of ``n``; picklable as a partial."""
    from torchrl.data import Unbounded
    from torchrl.envs import GymWrapper, SerialEnv
    from torchrl.envs.gym_like import default_info_dict_reader

    if n > 1:
        return SerialEnv(n, functools.partial(make_env_fn, env_id, env_kwargs, 1))
    make_id = env_make_id(env_id)
    # gym.make + GymWrapper (not GymEnv(id, **kwargs)): GymEnv reads some keyword names
    # itself, while the env's overrides must all reach MimicEnv.
    env = GymWrapper(MimicMetricsInfo(gym.make(make_id, **env_kwargs)))
    spec = {"mimic_metrics": Unbounded(shape=(len(METRIC_NAMES),), dtype=torch.float32)}
    env.set_info_dict_reader(default_info_dict_reader(["mimic_metrics"], spec=spec))
    return env


class VecMetricsInfo(gym.vector.VectorWrapper):
    """:class:`MimicMetricsInfo` for a vector env: ``info["mimic_metrics"]`` of shape (N, M)."""

    @property
    def autoreset_mode(self) -> Any:
        return self.env.autoreset_mode

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, _ = self.env.reset(**kwargs)
        return obs, {
            "mimic_metrics": np.full((self.num_envs, len(METRIC_NAMES)), np.nan, np.float32)
        }

    def step(self, actions: Any) -> tuple[Any, Any, Any, Any, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(actions)
        terms, errors = info["reward_terms"], info["tracking_errors"]
        cols = [terms[n] for n in TERM_NAMES] + [errors[n] for n in TRACKING_ERRORS]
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
    where = {"num_threads": num_threads} if backend == "mujoco" else {"device": device}
    venv = gym.make_vec(make_id, num_envs=n, vectorization_mode="vector_entry_point",
                        backend=backend, **where, **env_kwargs)  # fmt: skip
    on_device = {"device": device} if backend == "warp" else {}
    with QuietTorchRL():  # its reader of the final observations comes without a spec
        env = GymWrapper(VecMetricsInfo(venv), **on_device)
    spec = {"mimic_metrics": Unbounded(shape=(n, len(METRIC_NAMES)), dtype=torch.float32)}
    env.set_info_dict_reader(default_info_dict_reader(["mimic_metrics"], spec=spec))
    return env
