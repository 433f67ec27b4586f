"""`MimicSB3VecEnv`: stable-baselines3's ``VecEnv`` interface over one :class:`MimicVecEnv`.

SB3 expects finished envs to be reset inside ``step_wait`` with the last observation of the
episode in ``infos[i]["terminal_observation"]`` (and ``"TimeLimit.truncated"`` for
truncations): exactly Gymnasium's SAME_STEP autoreset of ``MimicVecEnv``, so the adapter only
moves fields. The per-robot info dicts stay small; the batched reward terms and tracking
errors of the last step are in :attr:`MimicSB3VecEnv.last_info` (arrays of shape (N,)).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from mimic_envs.envs import MimicVecEnv


class MimicSB3VecEnv(VecEnv):
    """SB3 ``VecEnv`` over N robots stepped in one process.

    Args:
        venv: the batched env (``gym.make_vec(id, num_envs=N)``).
    """

    def __init__(self, venv: MimicVecEnv) -> None:
        self.venv = venv
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions: np.ndarray | None = None
        self._seed: int | None = None
        self.last_info: dict[str, Any] = {}

    def reset(self) -> Any:
        obs, info = self.venv.reset(seed=self._seed)
        self._seed = None  # later resets continue each robot's generator
        self.last_info = info
        return obs

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        self._seed = seed
        return [None if seed is None else seed + i for i in range(self.num_envs)]

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> Any:
        obs, reward, terminated, truncated, info = self.venv.step(self._actions)
        self.last_info = info
        done = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(done).tolist():
            infos[i]["terminal_observation"] = info["final_obs"][i]
            infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            infos[i]["termination_reason"] = info["termination_reason"][i]
        return obs, reward.astype(np.float32), done, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self.venv, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *args: Any, indices: Any = None, **kw: Any) -> list:
        return [getattr(self.venv, method_name)(*args, **kw)] * len(self._indices(indices))

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False] * len(self._indices(indices))

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None] * self.num_envs

    def _indices(self, indices: Any) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, int):
            return [indices]
        return list(indices)
