"""The reward and observation tables compiled into a few whole-batch numpy calls.

:data:`~mimic_envs.envs.rewards.TERMS` and :data:`~mimic_envs.envs.observations.CHANNELS`
declare every reward term and observation channel as one named function over a
:class:`~mimic_envs.envs.batch_state.BatchState`; evaluated one by one they cost a few numpy
calls each, which at small N (``MimicEnv`` is N = 1) is most of a control step. This module
reads the same tables once, at construction, and evaluates them in a fixed handful of calls
over one preallocated (N, F) array that holds every field of the state side by side
(:class:`FlatState`; the :class:`BatchState` it hands out are views of it):

- the state: the reference rows of every robot (now, goal, lookahead) in one gather from the
  core's table of every row of the episode's cycles, already moved into that cycle
  (:class:`~.cycle_rows.CycleRows`; robots past those cycles get theirs computed);
- every term of shape :class:`~mimic_envs.envs.rewards.SumSq`: one gather of their ``a``
  columns, one of their ``b`` columns, one subtraction, one square, and one matrix product
  that sums each term's columns into its own column of the (N, T) values;
- every :class:`~mimic_envs.envs.rewards.HingeSum` term: one gather, one offset and one
  threshold vector, one matrix product;
- the terms without a declared shape (the rotation angle): their own function;
- the kernels: one ``exp`` over every ``reward_*`` column, one weight vector for all;
- the tracking errors declared as a square root of a term: one ``sqrt``; the mean absolute
  ones: one matrix product;
- the observation pool: one rotation of every ``body`` channel into the base frame (written
  into the flat array, minus the base-frame fields some channels subtract), then one gather
  of every ``field`` and ``body`` channel in pool order, and one subtraction of the fields
  that ``field`` channels with a ``minus`` subtract.

What is compiled and what is restated: the rewards and the pool restate no formula (fields,
context constants, weights and the pool order all come from the tables), but they evaluate a
term's declared shape instead of its function; :meth:`FlatState.fill` is a second
implementation of ``MimicCore.state`` (the same fields, computed with bulk in-place calls).
Both are compared with what they stand for when they are built, on a random state, and a
disagreement raises ``ValueError`` naming the term or field (:mod:`.fused_checks`: once per
process per robot and layout); ``tests/envs/test_fused_step.py`` checks the results against
the term and channel functions (to 1e-12) for both robots and every observation mode. The
fused path is numpy only (it writes in place, ``out=``); for arrays of any other module the
core evaluates the tables term by term (:func:`mimic_envs.envs.rewards.evaluate`,
:func:`mimic_envs.envs.observations.compute_pool`).
"""

from __future__ import annotations

import functools
import weakref
from typing import Any

import numpy as np

from mimic_envs.envs import fused_checks, rewards
from mimic_envs.envs.batch_state import BatchState, field_shapes
from mimic_envs.envs.body_kinematics import _Q2M, EE_ROWS, LegPointMap
from mimic_envs.envs.observations import CHANNELS, POOL, Layouts

_FROM_BACKEND = ("contacts", "fell", "actuator_force")  # BatchState fields read as they are
_ZERO, _MINUS_ONE = "zero", "minus_one"  # the constant columns
_POOL_BODY = "pool_body"  # FusedPool's base-frame vectors


def as_slice(index: np.ndarray) -> slice | np.ndarray:
    """``index`` as a slice when it is a contiguous run (a view instead of a gather)."""
    if len(index) and np.array_equal(index, np.arange(index[0], index[0] + len(index))):
        return slice(int(index[0]), int(index[0]) + len(index))
    return index


class FlatState:
    """Every :class:`BatchState` field of N robots in one preallocated (N, F) array.

    :meth:`fill` computes what ``MimicCore.state`` computes, with a few bulk calls that write
    into the array; the :class:`BatchState` it returns holds views of it. :meth:`columns`
    gives the columns of a field, so that the fused evaluations below gather any set of fields
    in one call. Every field has a place: a part of the ``qpos`` / ``qvel`` / ``reference``
    regions (:meth:`_field_views`), a region of its own (``own`` in ``__init__``) or the
    sensors; a field with none, or one that :meth:`fill` computes differently from
    ``MimicCore.state``, raises ``ValueError`` naming it when the state is built.

    Args:
        core: the env core (its backend, reference track and per-robot episode arrays).
        probe: a state of the core (sets every field's shape).
        rows: None: the array holds every robot of the core; an int R: it holds R robots
            picked at each :meth:`fill` (the few robots just reset, at the cost of the fused
            calls over R rows instead of the term-by-term path).
    """

    def __init__(self, core: Any, probe: BatchState, rows: int | None = None) -> None:
        # a weak reference: the core holds this state, and a cycle would keep a dropped env's
        # memory and physics threads until the garbage collector runs
        self._core = weakref.ref(core)
        self.picks = rows is not None
        n = core.num_envs if rows is None else rows
        self.field_shapes = field_shapes(probe)
        """Every :class:`BatchState` field's shape without the N axis."""
        self._shapes = {f: shape for f, shape in self.field_shapes.items()
                        if f not in _FROM_BACKEND}  # fmt: skip
        self._shapes[_ZERO] = self._shapes[_MINUS_ONE] = (1,)
        # the reference rows (now, goal, lookahead) and their moves as whole blocks
        self._k = k = len(core._rows_ahead)
        # per reference row: the core's row table (cycle-invariant columns, moved vectors,
        # quaternion, world end effectors), read in one gather
        self._rows = core.cycle_rows
        self._row_width = self._rows.width
        regions = {"qpos": 7 + probe.joint_pos.shape[1], "qvel": 6 + probe.joint_vel.shape[1],
                   "reference": k * self._row_width}  # fmt: skip
        own = ("root_rot", "root_ang_vel", "link_pos_body", "ee_rel", "action", "last_action",
               "prev_leg_vel", "dr_params", _ZERO, _MINUS_ONE)  # fmt: skip
        for name in own:
            if name not in self._shapes:
                raise ValueError(
                    f"FlatState's own region {name!r} is no BatchState field: remove it from "
                    "`own` in FlatState.__init__ (mimic_envs/envs/fused_step.py)"
                )
        widths = {**regions, **{f: int(np.prod(self._shapes[f])) for f in own}}
        # the observation channels rotated into the base frame (FusedPool writes them here)
        widths[_POOL_BODY] = 3 * sum(
            int(np.prod(self._shapes[CHANNELS[c].body[0]])) // 3
            for c in POOL
            if CHANNELS[c].body is not None
        )
        widths["contacts"] = probe.contacts.shape[1]
        widths["actuator_force"] = probe.actuator_force.shape[1]
        starts = np.cumsum([0, *widths.values()]).tolist()
        self._at = {
            name: (a, a + wd)
            for name, a, wd in zip(widths, starts[:-1], widths.values(), strict=True)
        }
        self.width = starts[-1]
        self.layout_key = (self.width, tuple(self.field_shapes.items()))
        """What the column layout depends on (a key of the construction checks' cache)."""
        self.flat = np.zeros((n, self.width))
        self.flat[:, self._at[_MINUS_ONE][0]] = -1.0
        self._views = self._field_views(self.flat)
        self._index_array = np.arange(self.width, dtype=np.intp)[None, :]
        self._index = self._field_views(self._index_array)
        fields = {f: self._index[f] for f in self._shapes if f not in (_ZERO, _MINUS_ONE)}
        self._index_state = BatchState(
            **fields,
            contacts=self._index["contacts"],
            fell=None,
            actuator_force=self._index["actuator_force"],
            xp=np,
        )
        # the "qpos" and "qvel" regions side by side, gathered from the physics state (time,
        # qpos, qvel, ...) in one take
        nq = core.backend.qpos.shape[1]
        self._state_index = np.concatenate(
            [1 + np.arange(7), 1 + core.leg_qpos, 1 + nq + np.arange(6), 1 + nq + core.joint_dofs]
        ).astype(np.intp)
        if self._at["qvel"][0] != self._at["qpos"][1]:
            raise ValueError("the qpos and qvel regions must be adjacent")
        self._products = np.empty((n, 4, 4))
        self._key = np.empty(n, dtype=np.intp)
        self._ahead = np.empty((n, k), dtype=np.intp)
        self._legs = LegPointMap(core.spec)
        self._track = core.track
        # the regions the fill writes, as views (made once)
        flat, v = self.flat, self._views
        self._out = {name: self._region(flat, name) for name in self._at}
        self._out["reference"] = self._out["reference"].reshape(n, k, self._row_width)
        self._out_state = flat[:, self._at["qpos"][0] : self._at["qvel"][1]]
        self._out["ang"] = v["root_ang_vel"][:, :, None]
        self._out["ang_body"] = v["root_ang_vel_body"][:, :, None]
        self._out["products"] = self._products.reshape(n, 16)
        self._out["ee_links"] = v["link_pos_body"][:, EE_ROWS]
        self._out["rot_t"] = v["root_rot"].transpose(0, 2, 1)
        # one state object whose fields are views of the flat array; only ``fell`` and the
        # cached joint errors change from step to step
        self._state = self.state(np.zeros(n, dtype=bool))
        cached = [
            k for k, a in vars(BatchState).items() if isinstance(a, functools.cached_property)
        ]
        self._recomputed = [k for k in cached
                            if not np.shares_memory(getattr(self._state, k), flat)]  # fmt: skip
        if not self.picks:
            fused_checks.check_fill(core, self)

    def region_columns(self, name: str) -> slice:
        """The columns of region ``name`` (a field, or ``"pool_body"``) of :attr:`flat`."""
        return slice(*self._at[name])

    def _region(self, x: np.ndarray, name: str) -> np.ndarray:
        a, b = self._at[name]
        return x[:, a:b]

    def _field_views(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """Every field as a view of ``x`` (the flat array, or its column numbers)."""
        n, k = x.shape[0], self._k
        col = self._rows.invariant_columns
        qpos, qvel = self._region(x, "qpos"), self._region(x, "qvel")
        ref = self._region(x, "reference").reshape(n, k, self._row_width)
        part = self._rows.columns
        table = ref[:, :, part["table"]]
        vec = ref[:, :, part["vectors"]].reshape(n, k, 7, 3)
        quat = ref[:, :, part["quat"]].reshape(n, k, 1, 4)  # (N, K, 1, 4): a view
        ee_world = ref[:, :, part["ee_world"]].reshape(n, k, 4, 3)
        views = {
            "root_pos": qpos[:, 0:3], "root_quat": qpos[:, 3:7], "joint_pos": qpos[:, 7:],
            "root_lin_vel": qvel[:, 0:3], "root_ang_vel_body": qvel[:, 3:6],
            "joint_vel": qvel[:, 6:],
            "ref_root_pos": vec[:, 0, 0], "ref_root_quat": quat[:, 0, 0],
            "ref_root_lin_vel": vec[:, 0, 1], "ref_root_ang_vel": vec[:, 0, 2],
            "ref_joint_pos": table[:, 0, col["joint_pos"]],
            "ref_joint_vel": table[:, 0, col["joint_vel"]], "ref_ee_rel": vec[:, 0, 3:],
            "goal_root_pos": vec[:, 1, 0], "goal_root_quat": quat[:, 1, 0],
            "goal_lin_vel_body": table[:, 1, col["lin_vel_body"]],
            "goal_ang_vel_body": table[:, 1, col["ang_vel_body"]],
            "goal_joint_pos": table[:, 1, col["joint_pos"]],
            "goal_joint_vel": table[:, 1, col["joint_vel"]],
            "goal_phase": table[:, 1, col["phase"]], "goal_gravity": table[:, 1, col["gravity"]],
            "look_root_pos": vec[:, 2:, 0], "look_joint_pos": table[:, 2:, col["joint_pos"]],
            "goal_ee_pos": ee_world[:, 1],
            "goal_ee_body": table[:, 1, col["ee_body"]].reshape(n, -1, 3),
            "contacts": self._region(x, "contacts"),
            "actuator_force": self._region(x, "actuator_force"),
        }  # fmt: skip
        for name, shape in self._shapes.items():
            if name not in views:
                if name not in self._at:
                    raise ValueError(
                        f"BatchState.{name} has no columns in FlatState: add it to `own` in "
                        "FlatState.__init__ and write it in FlatState.fill "
                        "(mimic_envs/envs/fused_step.py), or view it in FlatState._field_views "
                        "if it is part of qpos, qvel or a reference row"
                    )
                views[name] = self._region(x, name).reshape(n, *shape)
        extra = sorted(views.keys() - self.field_shapes.keys() - {_ZERO, _MINUS_ONE})
        if extra:
            raise ValueError(
                f"FlatState._field_views views {extra[0]!r}, which is no BatchState field: "
                "remove it there (mimic_envs/envs/fused_step.py)"
            )
        return views

    def array_of(self, s: BatchState) -> np.ndarray:
        """A new (N, F) array of ``s``'s fields in this layout (for checks: :attr:`flat` is
        left as it is)."""
        x = np.zeros((s.num_envs, self.width))
        x[:, self._at[_MINUS_ONE][0]] = -1.0
        for name, view in self._field_views(x).items():
            if name not in (_ZERO, _MINUS_ONE):
                view[...] = getattr(s, name)
        return x

    def columns(self, name: str) -> np.ndarray:
        """The flat-array columns of field ``name``, in the field's own C order: a field, a
        property of :class:`BatchState` that is a view of fields (``leg_vel``), or the
        constants ``"zero"`` / ``"minus_one"``."""
        if name in self._index:
            return self._index[name].reshape(-1)
        x = getattr(self._index_state, name)
        if not np.shares_memory(x, self._index_array):
            raise ValueError(
                f"BatchState.{name} is computed, not a view of fields: declare the term or "
                "channel with a function instead of a shape"
            )
        return np.asarray(x).reshape(-1)

    def state(self, fell: Any) -> BatchState:
        """The :class:`BatchState` whose fields are views of :attr:`flat`."""
        v = self._views
        fields = {f: v[f] for f in self._shapes if f not in (_ZERO, _MINUS_ONE)}
        return BatchState(**fields, contacts=v["contacts"], fell=fell,
                          actuator_force=v["actuator_force"], xp=np)  # fmt: skip

    def holds(self, s: BatchState) -> bool:
        """Whether ``s`` is the state whose fields are views of :attr:`flat`."""
        return s is self._state

    def load(self, s: BatchState) -> BatchState:
        """Copy every field of ``s`` into the flat array (N must match); returns the state
        that views it (as :meth:`fill` does)."""
        for name, view in self._views.items():
            if name not in (_ZERO, _MINUS_ONE):
                view[...] = getattr(s, name)
        return self._refresh(s.fell)

    def fill(self, action: np.ndarray, rows: np.ndarray | None = None) -> BatchState:
        """The state of every robot after a step (``action``: the action just applied), or
        of robots ``rows`` (as many as the array holds) when it was built with ``rows``.

        The returned object is the same at every call (its arrays are overwritten)."""
        c, v, out = self._core(), self._views, self._out
        b = c.backend
        if (rows is None) == self.picks:
            raise ValueError("FlatState.fill: pass rows exactly when the state was built with rows")
        if rows is None:
            state, index, cycle = b.state, c.index, c.cycle
            last, prev, dr_params = c.last_action, c.prev_leg_vel, c.dr_params
        else:
            state, index, cycle = (x[rows] for x in (b.state, c.index, c.cycle))
            last, prev, dr_params = c.last_action[rows], c.prev_leg_vel[rows], c.dr_params[rows]
        fell = b.sensors_into(out["contacts"], out["actuator_force"], rows)
        # (mode="clip": the indices are valid, and "raise" would buffer the output)
        state.take(self._state_index, axis=1, out=self._out_state, mode="clip")
        quat = v["root_quat"]
        np.multiply(quat[:, :, None], quat[:, None, :], out=self._products)
        np.matmul(out["products"], _Q2M, out=out["root_rot"])
        np.matmul(v["root_rot"], out["ang_body"], out=out["ang"])
        self._legs(v["joint_pos"], out=out["link_pos_body"])
        np.matmul(out["ee_links"], out["rot_t"], out=v["ee_rel"])
        key = self._key  # the row of (cycle, index) in the core's row table
        np.multiply(cycle, self._track.num_rows, out=key)
        key += index
        np.add(key[:, None], c._rows_ahead, out=self._ahead)
        self._rows.table.take(self._ahead, axis=0, out=out["reference"], mode="clip")
        if c.past_table:  # (their keys were clipped into the table: written over here)
            self._rows.fill_past(cycle, index, c._rows_ahead, out["reference"])
        out["action"][...] = action
        out["last_action"][...] = last
        out["prev_leg_vel"][...] = prev
        out["dr_params"][...] = dr_params
        return self._refresh(fell)

    def _refresh(self, fell: Any) -> BatchState:
        s = self._state
        s.fell = fell
        cache = s.__dict__
        for name in self._recomputed:  # derived values (not views): computed afresh
            cache.pop(name, None)
        return s


class FusedRewards:
    """:func:`rewards.evaluate` over a :class:`FlatState`, in a fixed number of array calls.

    The segmented sums are matrix products: column j of the gathered ``(a - b)^2`` (or of the
    clipped hinge excess) adds to its term's column of the (N, T) values with weight
    1 / divisor (or 1), and the mean-abs tracking errors are ``|a - b|`` times a matrix of
    1 / width. Sums therefore round as BLAS adds them (1e-15 of the term-by-term sums; the
    tests compare to 1e-12).

    Args:
        params: weights and kernel scales.
        ctx: the per-model constants of the costs.
        flat: the flat state whose columns it gathers.
    """

    def __init__(
        self, params: rewards.RewardParams, ctx: rewards.RewardContext, flat: FlatState
    ) -> None:
        terms = rewards.TERMS
        self._ctx = ctx
        sq = [(k, t.shape) for k, t in enumerate(terms) if isinstance(t.shape, rewards.SumSq)]
        hinge = [(k, t.shape) for k, t in enumerate(terms) if isinstance(t.shape, rewards.HingeSum)]
        self._other = [(k, t.fn) for k, t in enumerate(terms) if t.shape is None]
        a_cols = [flat.columns(f.a) for _, f in sq]
        zero = flat.columns(_ZERO)
        b_cols = [flat.columns(f.b) if f.b else np.repeat(zero, len(a)) for (_, f), a
                  in zip(sq, a_cols, strict=True)]  # fmt: skip
        if any(len(a) != len(b) for a, b in zip(a_cols, b_cols, strict=True)):
            raise ValueError("SumSq fields a and b must have the same size")
        self._a, self._b = _joined(a_cols), _joined(b_cols)
        divisors = [1.0 if f.divisor is None else float(getattr(ctx, f.divisor)) for _, f in sq]
        self._sq_map = _segment_map(
            [k for k, _ in sq], list(map(len, a_cols)), len(terms), divisors
        )
        x_cols = [flat.columns(f.x) for _, f in hinge]
        self._x = _joined(x_cols)
        self._hinge_map = _segment_map([k for k, _ in hinge], list(map(len, x_cols)), len(terms))

        def ctx_vector(name: str | None, width: int) -> np.ndarray:
            value = 0.0 if name is None else getattr(ctx, name)
            return np.broadcast_to(np.asarray(value, dtype=float), (width,))

        pairs = list(zip(hinge, map(len, x_cols), strict=True))
        self._offset = _joined([ctx_vector(f.offset, w) for (_, f), w in pairs], float)
        self._threshold = _joined([ctx_vector(f.threshold, w) for (_, f), w in pairs], float)
        kernel = np.array([t.kind == "reward" for t in terms])
        self._kernel = as_slice(np.flatnonzero(kernel))
        self._neg_scale = -np.array([params.scales[t.name] for t in terms])[kernel]
        self._weight = np.array([params.weights[t.name] for t in terms])
        self._kernel_weight = self._weight[kernel]
        index = {t.name: k for k, t in enumerate(terms)}
        tracking = rewards.TRACKING
        for e in tracking:
            for label, term in (("sqrt_of", e.sqrt_of), ("mean_abs_of", e.mean_abs_of)):
                if term is not None and term not in index:
                    raise ValueError(
                        f"{e.name}: {label}={term!r} names no reward term; name one of "
                        "rewards.TERMS or drop it (mimic_envs/envs/rewards.py)"
                    )
        self._sqrt = [e.name for e in tracking if e.sqrt_of]
        sqrt_cols = np.array([index[e.sqrt_of] for e in tracking if e.sqrt_of], dtype=np.intp)
        self._sqrt_cols = as_slice(sqrt_cols)
        # mean |a - b| over a SumSq term's columns: |d| @ (1 / width at those columns); a term
        # without that shape leaves the error to its function
        starts = np.cumsum([0, *map(len, a_cols)]).tolist()
        segment = {k: (starts[j], starts[j + 1]) for j, (k, _) in enumerate(sq)}
        mean_abs = [(e.name, segment[index[e.mean_abs_of]]) for e in tracking
                    if e.mean_abs_of and index[e.mean_abs_of] in segment]  # fmt: skip
        self._mean_abs = [name for name, _ in mean_abs]
        self._mean_map = np.zeros((len(self._a), len(mean_abs)))
        for j, (_, (lo, hi)) in enumerate(mean_abs):
            self._mean_map[lo:hi, j] = 1.0 / (hi - lo)
        fused = {*self._sqrt, *self._mean_abs}
        self._error_fns = [(e.name, e.fn) for e in tracking if e.name not in fused]
        fused_checks.check_shapes(self, flat, ctx)

    def raw(self, s: BatchState, flat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, T) unweighted values of every term (e or c), in :data:`rewards.TERMS` order, and
        the (N, E) mean-abs tracking errors (``self._mean_abs`` order)."""
        d = flat.take(self._a, axis=1)
        d -= flat.take(self._b, axis=1)
        means = np.abs(d) @ self._mean_map
        d *= d
        raw = d @ self._sq_map
        h = flat.take(self._x, axis=1)
        h -= self._offset
        np.abs(h, out=h)
        h -= self._threshold
        np.maximum(h, 0.0, out=h)
        raw += h @ self._hinge_map
        for k, fn in self._other:
            raw[:, k] = fn(s, self._ctx)
        return raw, means

    def __call__(
        self, s: BatchState, flat: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
        """(reward (N,), weighted terms (N, T) in TERMS order, tracking errors {E_*: (N,)})
        of the state ``s`` whose fields are the columns of ``flat``."""
        raw, means = self.raw(s, flat)
        values = raw * self._weight
        kern = self._kernel
        e = raw[:, kern] * self._neg_scale
        np.exp(e, out=e)
        e *= self._kernel_weight
        values[:, kern] = e
        reward = np.add.accumulate(values, axis=1)[:, -1]  # TERMS order: sum(terms)
        return reward, values, self.errors(s, raw, means)

    def errors(self, s: BatchState, raw: np.ndarray, means: np.ndarray) -> dict[str, Any]:
        """The tracking errors {E_*: (N,)} from the outputs of :meth:`raw`."""
        errors = dict(zip(self._sqrt, np.sqrt(raw[:, self._sqrt_cols]).T, strict=True))
        errors.update(zip(self._mean_abs, means.T, strict=True))
        if self._error_fns:
            named = dict(zip(rewards.TERM_NAMES, raw.T, strict=True))
            for name, fn in self._error_fns:
                errors[name] = fn(s, named)
        return {e: errors[e] for e in rewards.TRACKING_ERRORS}


def _joined(parts: list[np.ndarray], dtype: Any = np.intp) -> np.ndarray:
    return np.concatenate(parts) if parts else np.zeros(0, dtype=dtype)


def _segment_map(
    targets: list[int], widths: list[int], num_terms: int, divisors: list[float] | None = None
) -> np.ndarray:
    """(sum of widths, num_terms): rows of segment j add to column ``targets[j]``, weighted
    1 / ``divisors[j]``."""
    out = np.zeros((sum(widths), num_terms))
    lo = 0
    for j, (k, w) in enumerate(zip(targets, widths, strict=True)):
        out[lo : lo + w, k] = 1.0 / (divisors[j] if divisors else 1.0)
        lo += w
    return out


class FusedPool:
    """:func:`observations.compute_pool` over a :class:`FlatState`: one rotation of every
    ``body`` channel into the base frame, one gather of every ``field`` and ``body`` channel,
    one subtraction for the ``field`` channels with a ``minus``.

    Args:
        layouts: the channel layouts (their pool order is :data:`POOL`).
        flat: the flat state whose columns it gathers.
    """

    def __init__(self, layouts: Layouts, flat: FlatState) -> None:
        body = [n for n in POOL if CHANNELS[n].body is not None]
        world, origin, spans, at = [], [], {}, 0
        minus, minus_at = [], []  # the fields subtracted after the rotation, and where
        for name in body:
            w_name, o_name = CHANNELS[name].body
            w = flat.columns(w_name).reshape(-1, 3)
            o = flat.columns(o_name) if o_name else np.repeat(flat.columns(_ZERO), 3)
            world.append(w)
            origin.append(np.tile(o, (len(w), 1)))
            if CHANNELS[name].minus is not None:
                minus.append(flat.columns(CHANNELS[name].minus))
                minus_at.append(np.arange(3 * at, 3 * (at + len(w))))
            spans[name] = (at, at + len(w))
            at += len(w)
        self._minus = np.concatenate(minus) if minus else None
        self._minus_at = as_slice(np.concatenate(minus_at)) if minus else None
        self._world = np.concatenate(world).ravel() if body else np.zeros(0, np.intp)
        self._origin = np.concatenate(origin).ravel() if body else np.zeros(0, np.intp)
        self._num_vectors = at
        self._body = body_cols = flat.region_columns(_POOL_BODY)
        if body_cols.stop - body_cols.start != 3 * at:
            raise ValueError("the flat state's pool_body region does not fit the body channels")
        gather, self._computed = [], []
        field_minus, field_minus_at = [], []  # ``field - minus`` channels: subtracted after
        for name in POOL:
            c = CHANNELS[name]
            if c.field is not None:
                if c.minus is not None:
                    start = sum(map(len, gather))
                    field_minus.append(flat.columns(c.minus))
                    field_minus_at.append(start + np.arange(len(field_minus[-1])))
                gather.append(flat.columns(c.field))
            elif name in spans:
                a, b = spans[name]
                gather.append(body_cols.start + np.arange(3 * a, 3 * b))
            else:  # a channel with its own function: computed, then written in place
                start = sum(map(len, gather))
                size = layouts.pool[name].stop - layouts.pool[name].start
                gather.append(np.repeat(flat.columns(_ZERO), size))
                self._computed.append((slice(start, start + size), c.fn))
        self._gather = np.concatenate(gather)
        self._field_minus = np.concatenate(field_minus) if field_minus else None
        self._field_minus_at = as_slice(np.concatenate(field_minus_at)) if field_minus else None
        if len(self._gather) != layouts.pool_size:
            raise ValueError("the fused pool does not match the channel layouts")

    def __call__(self, s: BatchState, flat: np.ndarray) -> np.ndarray:
        """Every channel of every robot: (N, pool_size) float64."""
        n, v = len(flat), self._num_vectors
        w = flat.take(self._world, axis=1) - flat.take(self._origin, axis=1)
        body = flat[:, self._body].reshape(n, v, 3)  # a view: written in place
        np.matmul(w.reshape(n, v, 3), s.root_rot, out=body)  # R^T v, all at once
        if self._minus is not None:
            flat_body = body.reshape(n, 3 * v)
            flat_body[:, self._minus_at] -= flat.take(self._minus, axis=1)
        pool = flat.take(self._gather, axis=1)
        if self._field_minus is not None:
            pool[:, self._field_minus_at] -= flat.take(self._field_minus, axis=1)
        for sl, fn in self._computed:
            pool[:, sl] = fn(s)
        return pool
