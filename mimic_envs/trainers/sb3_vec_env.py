"""`MimicSB3VecEnv`: stable-baselines3's ``VecEnv`` interface over one :class:`MimicVecEnv`.

SB3 expects finished envs to be reset inside ``step_wait`` with the last observation of the
episode in ``infos[i]["terminal_observation"]`` (and ``"TimeLimit.truncated"`` for
truncations): exactly Gymnasium's SAME_STEP autoreset of ``MimicVecEnv``, so the adapter only
moves fields (and refuses a batched env with any other autoreset mode). The per-robot info
dicts stay small; the batched reward terms and tracking errors of the last step are in
:attr:`MimicSB3VecEnv.last_info` (arrays of shape (N,)).

Seeds (``seed(s)``: robot i gets ``s + i``) and options (``set_options``) wait for the next
``reset()``, as in SB3's own vec envs; the batched env takes one options dict for all robots.
``reset()`` fills :attr:`reset_infos` with each robot's ``phase``, ``cycle``,
``reference_index`` and ``dr_params`` (the autoresets inside ``step_wait`` leave them as they
are). The N robots are one batched env, so ``get_attr``, ``set_attr`` and ``env_method`` act
on all of them at once and refuse a strict subset of ``indices``.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env import VecEnv

from mimic_envs.envs import MimicVecEnv

RESET_INFO_KEYS = ("phase", "cycle", "reference_index", "dr_params")
"""Keys of the batched reset info copied, one robot's row each, into ``reset_infos``."""


class MimicSB3VecEnv(VecEnv):
    """SB3 ``VecEnv`` over N robots stepped in one process.

    Args:
        venv: the batched env (``gym.make_vec(id, num_envs=N)``) with SAME_STEP autoreset.

    Raises:
        ValueError: ``venv.autoreset_mode`` is not ``AutoresetMode.SAME_STEP``.
    """

    def __init__(self, venv: MimicVecEnv) -> None:
        mode = getattr(venv, "autoreset_mode", None)
        if mode != AutoresetMode.SAME_STEP:
            raise ValueError(
                f"MimicSB3VecEnv needs autoreset_mode SAME_STEP (the default); got {mode}"
            )
        self.venv = venv
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions: np.ndarray | None = None
        self.last_info: dict[str, Any] = {}

    def reset(self) -> Any:
        """Reset every robot with the seeds of ``seed()`` and the options of ``set_options()``
        (both used once), and fill :attr:`reset_infos`."""
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        obs, info = self.venv.reset(seed=seeds, options=self._batch_options())
        self._reset_seeds()  # later resets continue each robot's generator
        self._reset_options()
        self.last_info = info
        self.reset_infos = _per_robot_reset_infos(info, self.num_envs)
        return obs

    def _batch_options(self) -> dict[str, Any] | None:
        first = self._options[0] if self._options else {}
        if len(self._options) != self.num_envs or any(o != first for o in self._options):
            raise ValueError(
                "MimicSB3VecEnv wraps one batched env: reset options must be the same for every "
                "robot; call set_options(dict)"
            )
        return dict(first) or None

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
        """The batched env's attribute (one value for all robots), once per index."""
        idx = self._all_robots(indices, f"get_attr({attr_name!r}, indices={indices!r})")
        return [getattr(self.venv, attr_name)] * len(idx)

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        """Set the batched env's attribute (for all robots)."""
        if self._all_robots(indices, f"set_attr({attr_name!r}, ..., indices={indices!r})"):
            setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *args: Any, indices: Any = None, **kw: Any) -> list:
        """Call the batched env's method once (for all robots); its result, once per index."""
        idx = self._all_robots(indices, f"env_method({method_name!r}, indices={indices!r})")
        if not idx:
            return []
        return [getattr(self.venv, method_name)(*args, **kw)] * len(idx)

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False] * len(self._indices(indices))

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None] * self.num_envs

    def _indices(self, indices: Any) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, int | np.integer):
            return [int(indices)]
        return [int(i) for i in indices]

    def _all_robots(self, indices: Iterable[int] | int | None, call: str) -> list[int]:
        """``indices`` as a list, refusing one that names some robots but not all (or none)."""
        idx = self._indices(indices)
        if idx and set(idx) != set(range(self.num_envs)):
            raise NotImplementedError(
                f"MimicSB3VecEnv wraps one batched env: {call} cannot act on robots "
                f"{sorted(set(idx))} alone; call it without indices"
            )
        return idx


def _per_robot_reset_infos(info: dict[str, Any], n: int) -> list[dict[str, Any]]:
    """Robot i's row of the batched reset info's per-robot scalars (``RESET_INFO_KEYS``)."""
    keys = [k for k in RESET_INFO_KEYS if k in info]
    return [{k: _row(info[k], i) for k in keys} for i in range(n)]


def _row(values: Any, i: int) -> Any:
    row = np.asarray(values[i])
    return row.item() if row.ndim == 0 else row.copy()
