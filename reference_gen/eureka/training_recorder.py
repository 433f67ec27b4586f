"""What a candidate's training saw: per-checkpoint episode return and reward-component means.

Eureka's reward reflection reports, for every reward component, its mean per-step value at
checkpoints during training. The trainer plug-ins do not know about reward programs, so the
record is kept by the env itself: :class:`RecordingVecEnv` wraps the batched ``Eureka…`` env a
trainer steps, adds up ``info["reward_terms"]`` (the program's components, (N,) arrays) and the
rewards of every step, and at each checkpoint (a count of env steps, all robots together)
appends one :class:`CheckpointRecord` of the window since the previous checkpoint to a JSON
file, written atomically. The wrapper is reached through the gym id ``RECORDED_ID``
(``gym.make_vec("reference_gen.eureka.training_recorder:EurekaRecorded-v0", ...)``), so any
trainer that builds its env with ``gym.make_vec`` records without a change.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from mimic_envs.ground.files import write_json_atomic

__all__ = ["RECORDED_ID", "CheckpointRecord", "RecordingVecEnv", "make_recorded", "read_records"]

RECORDED_ID = "EurekaRecorded-v0"
"""The gym id of :func:`make_recorded` (registered when this module is imported)."""


@dataclass
class CheckpointRecord:
    """The training window that ended at one checkpoint.

    Attributes:
        env_steps: env steps trained when the checkpoint was reached (all robots).
        episode_return: mean return of the episodes that ended in the window (when none ended:
            the mean return so far of the running episodes).
        episode_length: mean length of those episodes, control steps.
        episodes: episodes that ended in the window.
        components: per reward component, its mean per-step value over the window.
    """

    env_steps: int
    episode_return: float
    episode_length: float
    episodes: int
    components: dict[str, float] = field(default_factory=dict)


class RecordingVecEnv(gym.vector.VectorWrapper):
    """Records :class:`CheckpointRecord` s of a batched env into ``path`` (see the module doc).

    Args:
        env: the batched env (``info["reward_terms"]``: dict of (N,) arrays).
        path: the JSON file (a list of records) rewritten at every checkpoint.
        checkpoints: env-step counts of the checkpoints, ascending.
    """

    def __init__(self, env: gym.vector.VectorEnv, path: str | Path, checkpoints: list[int]):
        super().__init__(env)
        self.path = Path(path)
        self.checkpoints = sorted(int(c) for c in checkpoints)
        self.records: list[CheckpointRecord] = []
        self.steps = 0
        n = env.num_envs
        self._returns = np.zeros(n)
        self._lengths = np.zeros(n, dtype=int)
        self._reset_window()

    def __getattr__(self, name: str) -> Any:  # dt, robot_spec ... of the wrapped env
        if name.startswith("_"):
            raise AttributeError(name)
        return getattr(self.env, name)

    def _reset_window(self) -> None:
        self._sums: dict[str, float] = {}
        self._counts: dict[str, int] = {}
        self._finished: list[tuple[float, int]] = []
        self._window_steps = 0

    def step(self, actions: Any) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict]:
        obs, reward, terminated, truncated, info = self.env.step(actions)
        reward = np.asarray(reward, dtype=float).reshape(-1)
        for name, values in (info.get("reward_terms") or {}).items():
            v = np.asarray(values, dtype=float).reshape(-1)
            ok = np.isfinite(v)
            self._sums[name] = self._sums.get(name, 0.0) + float(v[ok].sum())
            self._counts[name] = self._counts.get(name, 0) + int(ok.sum())
        self._returns += reward
        self._lengths += 1
        done = np.asarray(terminated, dtype=bool) | np.asarray(truncated, dtype=bool)
        for i in np.flatnonzero(done).tolist():
            self._finished.append((float(self._returns[i]), int(self._lengths[i])))
            self._returns[i] = 0.0
            self._lengths[i] = 0
        self.steps += self.num_envs
        self._window_steps += self.num_envs
        if len(self.records) < len(self.checkpoints) and (
            self.steps >= self.checkpoints[len(self.records)]
        ):
            self._record()
        return obs, reward, terminated, truncated, info

    def _record(self) -> None:
        if self._finished:
            ret = float(np.mean([r for r, _ in self._finished]))
            length = float(np.mean([n for _, n in self._finished]))
        else:
            ret, length = float(self._returns.mean()), float(self._lengths.mean())
        comps = {k: self._sums[k] / self._counts[k] for k in self._sums if self._counts[k]}
        self.records.append(CheckpointRecord(self.steps, ret, length, len(self._finished), comps))
        self._reset_window()
        write_json_atomic(self.path, [asdict(r) for r in self.records])

    def close(self, **kwargs: Any) -> None:
        # a run stopped early (time budget) still reports its last window
        if self._window_steps and len(self.records) < len(self.checkpoints):
            self._record()
        super().close(**kwargs)


def make_recorded(
    *,
    eureka_id: str,
    record_path: str,
    checkpoints: list[int],
    num_envs: int = 1,
    num_threads: int | None = None,
    obs_mode: str | None = None,
    **kwargs: Any,
) -> RecordingVecEnv:
    """``gym.make_vec(eureka_id, num_envs)`` wrapped in a :class:`RecordingVecEnv`.

    The other keyword arguments (``reward=``, ``obs_mode=`` ...) go to the env.
    """
    if obs_mode is not None:
        kwargs["obs_mode"] = obs_mode
    env = gym.make_vec(
        eureka_id,
        num_envs=num_envs,
        vectorization_mode="vector_entry_point",
        num_threads=num_threads,
        **kwargs,
    )
    return RecordingVecEnv(env, record_path, checkpoints)


def read_records(path: str | Path) -> list[CheckpointRecord]:
    """The records a :class:`RecordingVecEnv` wrote (empty when it wrote none)."""
    path = Path(path)
    if not path.is_file():
        return []
    return [CheckpointRecord(**r) for r in json.loads(path.read_text())]


if RECORDED_ID not in gym.registry:
    gym.register(
        id=RECORDED_ID,
        entry_point=None,
        vector_entry_point=f"{__name__}:make_recorded",
    )
