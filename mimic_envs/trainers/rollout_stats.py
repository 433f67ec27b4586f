"""Training-time bookkeeping shared by the trainers: per-rollout means and a progress bar.

Scalar names (as in CleanRL): ``charts/episode_reward``, ``charts/episode_length``,
``charts/step_reward``, ``charts/imitation_reward`` (the ``reward_*`` terms per step),
``reward/<term>`` for each weighted reward term of ``info["reward_terms"]``, ``err/<E_*>`` for
each tracking error of ``info["tracking_errors"]``.

The progress bar (:func:`progress_postfix`) shows the mean episode length, the imitation
reward per step and the base position error E_RP. The reward per step can fall while the
policy improves: longer episodes reach the harder parts of a motion (and the falls at its
end), which the short episodes of an early policy never saw; the episode length rising is the
first sign of learning.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np


class RolloutStats:
    """Accumulates per-step info dicts from vectorized envs and returns means on ``flush``."""

    def __init__(self) -> None:
        self._sums: dict[str, float] = defaultdict(float)
        self._counts: dict[str, int] = defaultdict(int)
        self._ep_returns: np.ndarray | None = None
        self._ep_lengths: np.ndarray | None = None
        self._finished: list[tuple[float, int]] = []
        self.last: dict[str, float] = {}
        """The most recent flushed means."""

    def _add(self, key: str, value: float) -> None:
        if np.isfinite(value):
            self._sums[key] += float(value)
            self._counts[key] += 1

    def add(
        self, infos: Iterable[Mapping[str, Any]], rewards: np.ndarray, dones: np.ndarray
    ) -> None:
        """Record one vectorized step."""
        rewards = np.asarray(rewards, dtype=float).reshape(-1)
        dones = np.asarray(dones, dtype=bool).reshape(-1)
        if self._ep_returns is None or self._ep_returns.shape != rewards.shape:
            self._ep_returns = np.zeros_like(rewards)
            self._ep_lengths = np.zeros(rewards.shape, dtype=int)
        self._ep_returns += rewards
        self._ep_lengths += 1
        for r in rewards:
            self._add("charts/step_reward", r)
        for info in infos:
            imitation = 0.0
            for name, value in (info.get("reward_terms") or {}).items():
                self._add(f"reward/{name}", value)
                imitation += value if name.startswith("reward_") else 0.0
            if info.get("reward_terms"):
                self._add("charts/imitation_reward", imitation)
            for name, value in (info.get("tracking_errors") or {}).items():
                self._add(f"err/{name}", value)
        self._finish(dones)

    def add_batch(self, info: Mapping[str, Any], rewards: np.ndarray, dones: np.ndarray) -> None:
        """Record one step of a batched env whose info holds arrays of shape (N,)."""
        rewards = np.asarray(rewards, dtype=float).reshape(-1)
        dones = np.asarray(dones, dtype=bool).reshape(-1)
        if self._ep_returns is None or self._ep_returns.shape != rewards.shape:
            self._ep_returns = np.zeros_like(rewards)
            self._ep_lengths = np.zeros(rewards.shape, dtype=int)
        self._ep_returns += rewards
        self._ep_lengths += 1
        self._add_many("charts/step_reward", rewards)
        terms = info.get("reward_terms") or {}
        for name, values in terms.items():
            self._add_many(f"reward/{name}", values)
        if terms:
            imitation = sum(v for k, v in terms.items() if k.startswith("reward_"))
            self._add_many("charts/imitation_reward", imitation)
        for name, values in (info.get("tracking_errors") or {}).items():
            self._add_many(f"err/{name}", values)
        self._finish(dones)

    def _add_many(self, key: str, values: Any) -> None:
        v = np.asarray(values, dtype=float)
        ok = np.isfinite(v)
        self._sums[key] += float(v[ok].sum())
        self._counts[key] += int(ok.sum())

    def _finish(self, dones: np.ndarray) -> None:
        for i in np.flatnonzero(dones):
            self._finished.append((float(self._ep_returns[i]), int(self._ep_lengths[i])))
            self._ep_returns[i] = 0.0
            self._ep_lengths[i] = 0

    def flush(self) -> dict[str, float]:
        """Means since the last flush (episode figures only when an episode ended)."""
        out = {k: self._sums[k] / self._counts[k] for k in self._sums if self._counts[k]}
        if self._finished:
            out["charts/episode_reward"] = float(np.mean([r for r, _ in self._finished]))
            out["charts/episode_length"] = float(np.mean([n for _, n in self._finished]))
        self._sums.clear()
        self._counts.clear()
        self._finished.clear()
        self.last = {**self.last, **out}
        return out


def progress_postfix(scalars: Mapping[str, float]) -> dict[str, str]:
    """The progress bar's figures: mean episode length (steps), imitation reward per step,
    the mean base position error per step (m; ``mimic eval`` calls it ``E_RP_norm``, its
    ``E_RP`` is the paper's mean squared error); ``-`` until known."""

    def fmt(key: str, spec: str) -> str:
        v = scalars.get(key)
        return "-" if v is None or not np.isfinite(v) else format(v, spec)

    return {
        "ep_len": fmt("charts/episode_length", ".0f"),
        "imit/step": fmt("charts/imitation_reward", ".3f"),
        "E_RP_norm": fmt("err/E_RP", ".3f"),
    }


class _NoBar:
    def update(self, n: int = 1) -> None:
        pass

    def set_postfix(self, **kwargs: Any) -> None:
        pass

    def close(self) -> None:
        pass


def make_progress(total: int, desc: str, enabled: bool = True) -> Any:
    """A tqdm progress bar over env steps (a silent stand-in when disabled or unavailable),
    redrawn about once a minute when stderr is not a terminal
    (:func:`~mimic_envs.progress.paced_tqdm`)."""
    if not enabled:
        return _NoBar()
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return _NoBar()
    from mimic_envs.progress import paced_tqdm

    return paced_tqdm(tqdm, total=total, desc=desc, unit="step", unit_scale=True,
                      dynamic_ncols=True)  # fmt: skip
