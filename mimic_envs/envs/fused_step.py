"""The reward and observation tables compiled into a few whole-batch numpy calls.

:data:`~mimic_envs.envs.rewards.TERMS` and :data:`~mimic_envs.envs.observations.CHANNELS`
declare every reward term and observation channel as one named function over a
:class:`~mimic_envs.envs.batch_state.BatchState`; evaluated one by one they cost a few numpy
calls each, which at small N (``MimicEnv`` is N = 1) is most of a control step. This module
reads the same tables once, at construction, and evaluates them in a fixed handful of calls:

- every term of shape :class:`~mimic_envs.envs.rewards.SumSq`: one concatenation of their
  ``a`` fields, one of their ``b`` fields, one subtraction, one square, one segmented sum;
- every :class:`~mimic_envs.envs.rewards.HingeSum` term: the same with one offset and one
  threshold vector;
- the terms without a declared shape (the rotation angle): their own function;
- the kernels: one ``exp`` over every ``reward_*`` column, one weight vector for all;
- the tracking errors declared as a square root of a term: one ``sqrt``;
- the observation pool: every ``body`` channel in one rotation into the base frame, then one
  concatenation of every channel in pool order.

Nothing here restates a formula: the fields, context constants, weights and pool order all
come from the tables, and ``tests/envs/test_fused_step.py`` checks the results against the
term and channel functions (to 1e-12) for both robots and every observation mode. The fused
path is numpy only (it uses ``np.add.reduceat``); the core evaluates the tables term by term
(:func:`mimic_envs.envs.rewards.evaluate`, :func:`~mimic_envs.envs.observations.compute_pool`)
for arrays of any other module.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mimic_envs.envs import rewards
from mimic_envs.envs.batch_state import BatchState
from mimic_envs.envs.observations import CHANNELS, POOL, Layouts


def _width(x: Any) -> int:
    return int(np.prod(np.shape(x)[1:], dtype=int))


class FusedRewards:
    """:func:`rewards.evaluate` for numpy states, in a fixed number of array calls.

    Args:
        params: weights and kernel scales.
        ctx: the per-model constants of the costs.
        probe: any state of the robot (sets the field widths).
    """

    def __init__(
        self, params: rewards.RewardParams, ctx: rewards.RewardContext, probe: BatchState
    ) -> None:
        terms = rewards.TERMS
        self._ctx = ctx
        self._sq = [(k, t.shape) for k, t in enumerate(terms) if isinstance(t.shape, rewards.SumSq)]
        self._hinge = [(k, t.shape) for k, t in enumerate(terms)
                       if isinstance(t.shape, rewards.HingeSum)]  # fmt: skip
        self._other = [(k, t.fn) for k, t in enumerate(terms) if t.shape is None]
        self._sq_cols = np.array([k for k, _ in self._sq], dtype=np.intp)
        self._hinge_cols = np.array([k for k, _ in self._hinge], dtype=np.intp)
        widths = [_width(getattr(probe, f.a)) for _, f in self._sq]
        self._sq_starts = np.cumsum([0, *widths[:-1]]).astype(np.intp)
        self._sq_divisor = np.array(
            [1.0 if f.divisor is None else float(getattr(ctx, f.divisor)) for _, f in self._sq]
        )
        self._sq_b_width = {k: w for (k, f), w in zip(self._sq, widths, strict=True) if f.b is None}
        self._zeros: dict[tuple[int, int], np.ndarray] = {}
        h_widths = [_width(getattr(probe, f.x)) for _, f in self._hinge]
        self._hinge_starts = np.cumsum([0, *h_widths[:-1]]).astype(np.intp)

        def ctx_vector(name: str | None, width: int) -> np.ndarray:
            value = 0.0 if name is None else getattr(ctx, name)
            return np.broadcast_to(np.asarray(value, dtype=float), (width,))

        self._hinge_offset = np.concatenate(
            [ctx_vector(f.offset, w) for (_, f), w in zip(self._hinge, h_widths, strict=True)]
        )
        self._hinge_threshold = np.concatenate(
            [ctx_vector(f.threshold, w) for (_, f), w in zip(self._hinge, h_widths, strict=True)]
        )
        self._kernel = np.array([t.kind == "reward" for t in terms])
        self._kernel_cols = np.flatnonzero(self._kernel)
        self._neg_scale = -np.array([params.scales[t.name] for t in terms])[self._kernel]
        self._weight = np.array([params.weights[t.name] for t in terms])
        self._kernel_weight = self._weight[self._kernel]
        index = {t.name: k for k, t in enumerate(terms)}
        self._sqrt = [(e.name, index[e.sqrt_of]) for e in rewards.TRACKING if e.sqrt_of]
        self._sqrt_cols = np.array([k for _, k in self._sqrt], dtype=np.intp)
        self._error_fns = [(e.name, e.fn) for e in rewards.TRACKING if not e.sqrt_of]

    def _flat(self, s: BatchState, name: str) -> np.ndarray:
        x = getattr(s, name)
        return x if x.ndim == 2 else x.reshape(len(x), -1)

    def raw(self, s: BatchState) -> np.ndarray:
        """(N, T) unweighted values of every term (e or c), in :data:`rewards.TERMS` order."""
        n = s.num_envs
        out = np.empty((n, len(rewards.TERMS)))
        a = np.concatenate([self._flat(s, f.a) for _, f in self._sq], axis=1)
        b = np.concatenate([self._flat(s, f.b) if f.b else self._zero(n, k) for k, f in self._sq],
                           axis=1)  # fmt: skip
        d = a - b
        sums = np.add.reduceat(d * d, self._sq_starts, axis=1)
        out[:, self._sq_cols] = sums / self._sq_divisor
        x = np.concatenate([self._flat(s, f.x) for _, f in self._hinge], axis=1)
        excess = np.maximum(np.abs(x - self._hinge_offset) - self._hinge_threshold, 0.0)
        out[:, self._hinge_cols] = np.add.reduceat(excess, self._hinge_starts, axis=1)
        for k, fn in self._other:
            out[:, k] = fn(s, self._ctx)
        return out

    def _zero(self, n: int, k: int) -> np.ndarray:
        z = self._zeros.get((n, k))
        if z is None:
            z = self._zeros[n, k] = np.zeros((n, self._sq_b_width[k]))
        return z

    def __call__(self, s: BatchState) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
        """(reward (N,), weighted terms (N, T) in TERMS order, tracking errors {E_*: (N,)})."""
        raw = self.raw(s)
        values = raw * self._weight
        values[:, self._kernel_cols] = self._kernel_weight * np.exp(
            raw[:, self._kernel_cols] * self._neg_scale
        )
        reward = np.cumsum(values, axis=1)[:, -1]  # in TERMS order, as the terms add up
        roots = np.sqrt(raw[:, self._sqrt_cols])
        errors = {name: roots[:, j] for j, (name, _) in enumerate(self._sqrt)}
        if self._error_fns:
            named = dict(zip(rewards.TERM_NAMES, raw.T, strict=True))
            for name, fn in self._error_fns:
                errors[name] = fn(s, named)
        errors = {e.name: errors[e.name] for e in rewards.TRACKING}  # declared order
        return reward, values, errors


class FusedPool:
    """:func:`observations.compute_pool` for numpy states: one rotation of every ``body``
    channel into the base frame, then one concatenation in pool order.

    Args:
        layouts: the channel layouts (their pool order is :data:`POOL`).
        probe: any state of the robot (sets the number of vectors of each ``body`` channel).
    """

    def __init__(self, layouts: Layouts, probe: BatchState) -> None:
        self._size = layouts.pool_size
        body = [n for n in POOL if CHANNELS[n].body is not None]
        counts = []
        for name in body:
            w = getattr(probe, CHANNELS[name].body[0])
            counts.append(1 if w.ndim == 2 else w.shape[1])
        ends = np.cumsum(counts).tolist()
        self._body = {n: (e - c, e) for n, c, e in zip(body, counts, ends, strict=True)}
        self._body_names = body
        origin = np.zeros((ends[-1] if ends else 0, 1))
        for name, (lo, hi) in self._body.items():
            origin[lo:hi] = CHANNELS[name].body[1] is not None
        self._origin_mask = origin
        if any(CHANNELS[n].body[1] not in (None, "root_pos") for n in body):
            raise ValueError("fused body channels take vectors relative to root_pos only")
        self._pieces = [
            ("field", CHANNELS[n].field) if CHANNELS[n].field is not None
            else ("body", self._body[n]) if n in self._body
            else ("fn", CHANNELS[n].fn)
            for n in POOL
        ]  # fmt: skip

    def __call__(self, s: BatchState) -> np.ndarray:
        """Every channel of every robot: (N, pool_size) float64."""
        n = s.num_envs
        if self._body_names:
            world = np.concatenate(
                [_vectors(getattr(s, CHANNELS[b].body[0])) for b in self._body_names], axis=1
            )
            world -= self._origin_mask * s.root_pos[:, None, :]
            body = np.matmul(world, s.root_rot)  # R^T v of every vector at once
        parts = []
        for kind, what in self._pieces:
            if kind == "field":
                x = getattr(s, what)
                parts.append(x if x.ndim == 2 else x.reshape(n, -1))
            elif kind == "body":
                parts.append(body[:, what[0] : what[1]].reshape(n, -1))
            else:
                parts.append(what(s))
        return np.concatenate(parts, axis=1)


def _vectors(x: np.ndarray) -> np.ndarray:
    return x[:, None, :] if x.ndim == 2 else x
