"""Observation channels, declared once, and the three observations built from them.

Every channel is a named function of the :class:`~mimic_envs.envs.batch_state.BatchState`
returning (N, size) values, with its unit and meaning (:data:`CHANNELS`). The teacher
(privileged) observation, the deployable student observation and the privileged block are
orderings of channel names (:data:`TEACHER`, :data:`STUDENT`, :data:`PRIVILEGED`); the student
adds a history of its proprio channels (:data:`STUDENT_PROPRIO`) over the last H control
steps. ``env.obs_layout``, the env docstring's table and the noise scales all come from
these declarations.

Frames: "body" is the simulated base frame, "ref" the reference base frame; quaternions are
(w, x, y, z); joint order is the robot spec's (FL, FR, RL, RR x hip, thigh, calf), then the
Go2-W wheels.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from mimic_envs.envs.batch_state import NUM_LEG_JOINTS, BatchState, array_namespace
from mimic_envs.envs.body_kinematics import NUM_LINK_POINTS
from mimic_envs.envs.randomization import DR_PARAM_NAMES
from mimic_envs.robots import LEGS

GOAL_STEP = 1
"""The goal block describes the reference this many control steps ahead: the target that the
next action is rewarded against."""

NUM_DR_PARAMS = len(DR_PARAM_NAMES)
NUM_LEGS = len(LEGS)


def _flat(s: BatchState, x: Any) -> Any:
    return s.xp.reshape(x, (x.shape[0], -1))


def _gravity_body(s: BatchState) -> Any:
    return -s.root_rot[:, 2, :]  # R^T (0, 0, -1)


@dataclass(frozen=True)
class Channel:
    """One observation channel: a :class:`BatchState` field (``field``), a world-frame field
    in the base frame (``body``), or any function of the state (``fn``)."""

    name: str
    size: Callable[[int, int, int], int]
    """Size from (joint velocity channels, actions, lookahead steps)."""
    unit: str
    meaning: str
    fn: Callable[[BatchState], Any] | None = None
    """The channel's values (N, size); derived from ``field`` or ``body`` when they are set."""
    noise: str | None = None
    """:class:`~mimic_envs.envs.config.NoiseConfig` field of its noise half-width."""
    field: str | None = None
    """The channel is this field, flattened to (N, size)."""
    body: tuple[str, str | None] | None = None
    """(world field, origin field): the channel is ``R^T (world - origin)``, flattened; the
    world field has shape (N, 3) or (N, K, 3), the origin (N, 3) or ``None`` (0)."""
    minus: str | None = None
    """A field of the channel's vectors' shape, subtracted from ``field`` or, for ``body``,
    after the rotation."""

    def __post_init__(self) -> None:
        if self.fn is None:
            object.__setattr__(self, "fn", self._derived_fn())

    def _derived_fn(self) -> Callable[[BatchState], Any]:
        if self.field is not None:
            name, minus = self.field, self.minus
            if minus is None:
                return lambda s: _flat(s, getattr(s, name))
            return lambda s: _flat(s, getattr(s, name) - getattr(s, minus))
        if self.body is not None:
            (world, origin), minus = self.body, self.minus

            def body(s: BatchState) -> Any:
                w = getattr(s, world)
                w = w[:, None, :] if w.ndim == 2 else w
                if origin is not None:
                    w = w - getattr(s, origin)[:, None, :]
                b = s.to_body(w)
                return _flat(s, b if minus is None else b - getattr(s, minus))

            return body
        raise ValueError(f"channel {self.name!r} needs fn, field or body")


def _n(k: int) -> Callable[[int, int, int], int]:
    return lambda nj, na, nl: k


_NJ = NUM_LEG_JOINTS
CHANNELS: dict[str, Channel] = {c.name: c for c in (
    Channel("proprio/root_quat", _n(4), "-", "base orientation, world",
            noise="root_quat", field="root_quat"),
    Channel("proprio/projected_gravity", _n(3), "-", "gravity direction, body",
            _gravity_body, "projected_gravity"),
    Channel("proprio/root_ang_vel", _n(3), "rad/s", "base angular velocity, body",
            noise="root_ang_vel", field="root_ang_vel_body"),
    Channel("proprio/joint_pos", _n(_NJ), "rad", f"{_NJ} leg joint angles",
            noise="joint_pos", field="joint_pos"),
    Channel("proprio/joint_vel", lambda nj, na, nl: nj, "rad/s",
            "leg joint velocities (+ 4 wheels on Go2-W)", noise="joint_vel", field="joint_vel"),
    Channel("proprio/last_action", lambda nj, na, nl: na, "-", "previous action, clipped",
            field="action"),
    Channel("goal/root_pos_error", _n(3), "m", "reference minus base position, body",
            body=("goal_root_pos", "root_pos")),
    Channel("goal/ref_root_quat", _n(4), "-", "reference orientation, world",
            field="goal_root_quat"),
    Channel("goal/ref_projected_gravity", _n(3), "-", "gravity direction, ref",
            field="goal_gravity"),
    Channel("goal/ref_lin_vel", _n(3), "m/s", "reference velocity, ref",
            field="goal_lin_vel_body"),
    Channel("goal/ref_ang_vel", _n(3), "rad/s", "reference angular velocity, ref",
            field="goal_ang_vel_body"),
    Channel("goal/ref_joint_pos", _n(_NJ), "rad", "reference leg joint angles",
            field="goal_joint_pos"),
    Channel("goal/ref_joint_vel", lambda nj, na, nl: nj, "rad/s",
            "reference joint (+ wheel) velocities", field="goal_joint_vel"),
    Channel("goal/phase", _n(3), "-", "phi, sin 2 pi phi, cos 2 pi phi", field="goal_phase"),
    Channel("goal/ee_error", _n(3 * NUM_LEGS), "m",
            "reference minus actual end-effector world positions (4 x 3), in the body frame",
            body=("goal_ee_pos", "root_pos"), minus="ee_pos_body"),
    Channel("goal/ee_error_body", _n(3 * NUM_LEGS), "m",
            "reference minus actual end effectors (4 x 3), each in its own base frame",
            field="goal_ee_body", minus="ee_pos_body"),
    Channel("privileged/base_lin_vel", _n(3), "m/s", "base linear velocity, body",
            body=("root_lin_vel", None)),
    Channel("privileged/link_pos", _n(3 * NUM_LINK_POINTS), "m",
            f"thighs, calves, end effectors ({NUM_LINK_POINTS} x 3), body", field="link_pos_body"),
    Channel("privileged/base_height", _n(1), "m", "base height above the floor",
            field="base_height"),
    Channel("privileged/contacts", _n(NUM_LEGS), "-", "end-effector ground contact (0/1)",
            field="contacts"),
    Channel("privileged/lookahead_root_offset", lambda nj, na, nl: 3 * nl, "m",
            "reference minus base position at each lookahead, body",
            body=("look_root_pos", "root_pos")),
    Channel("privileged/lookahead_joint_pos", lambda nj, na, nl: _NJ * nl, "rad",
            "reference leg joint angles at each lookahead", field="look_joint_pos"),
    Channel("privileged/dr_params", _n(NUM_DR_PARAMS), "-",
            "randomization: friction, base mass, link mass, motor strength, kp, kd, push "
            "(0 = nominal)", field="dr_params"),
)}  # fmt: skip

PRIVILEGED: tuple[str, ...] = (
    "privileged/base_lin_vel", "privileged/link_pos", "privileged/base_height",
    "privileged/contacts", "privileged/lookahead_root_offset",
    "privileged/lookahead_joint_pos", "privileged/dr_params",
)  # fmt: skip
_GOAL: tuple[str, ...] = (
    "goal/ref_lin_vel", "goal/ref_ang_vel", "goal/ref_joint_pos", "goal/ref_joint_vel",
    "goal/phase",
)  # fmt: skip
_PROPRIO: tuple[str, ...] = (
    "proprio/root_ang_vel",
    "proprio/joint_pos",
    "proprio/joint_vel",
    "proprio/last_action",
)
TEACHER: tuple[str, ...] = (
    "proprio/root_quat",
    *_PROPRIO,
    "goal/root_pos_error",
    "goal/ref_root_quat",
    *_GOAL,
    "goal/ee_error",
) + PRIVILEGED
"""Channels of the teacher observation, in order."""
STUDENT_PROPRIO: tuple[str, ...] = ("proprio/projected_gravity", *_PROPRIO)
"""One frame of the student's history."""
STUDENT: tuple[str, ...] = (
    *STUDENT_PROPRIO,
    "goal/ref_projected_gravity",
    *_GOAL,
    "goal/ee_error_body",
)
"""Channels of the student observation, in order, before the history. Each is computable on
the robot (IMU, joint encoders, the previous action) and the reference: none depends on the
base's world position or heading (the teacher's ``goal/ee_error`` does, so the student gets
``goal/ee_error_body``, both end-effector sets in their own base frame)."""
OBSERVATION_VERSION = 2
"""Raised when a student channel changes meaning at the same size; ``policy.json`` records it,
and loading a Mimic student of an older version is refused. Version 1 (not recorded): the
student's end-effector error was the world-frame ``goal/ee_error``, since replaced by
``goal/ee_error_body``."""
HISTORY = "history"
HISTORY_DOC = ("-", "student proprio of the previous H control steps, oldest first (H x P)")
POOL: tuple[str, ...] = tuple(dict.fromkeys((*TEACHER, *STUDENT, *PRIVILEGED)))
"""Every channel an observation uses, computed once per step: the teacher's, then those of the
student (and the privileged block) that the teacher lacks, in their order."""

CHANNEL_DOCS: dict[str, tuple[str, str]] = {
    **{n: (c.unit, c.meaning) for n, c in CHANNELS.items()},
    HISTORY: HISTORY_DOC,
}
"""name -> (unit, meaning), for docs and logs."""


@dataclass(frozen=True)
class Layouts:
    """Channel slices of every observation kind, plus the gather indices into the pool."""

    pool: dict[str, slice]
    teacher: dict[str, slice]
    student: dict[str, slice]
    privileged: dict[str, slice]
    pool_size: int
    teacher_size: int
    student_index: np.ndarray
    """Indices of the student's non-history channels in the pool."""
    privileged_index: np.ndarray
    student_proprio_index: np.ndarray
    """Indices (in the pool) of one student proprio frame, the unit of the history."""
    history_length: int

    @property
    def student_size(self) -> int:
        return len(self.student_index) + self.history_length * len(self.student_proprio_index)


def channel_slices(channels: list[tuple[str, int]]) -> tuple[dict[str, slice], int]:
    """Consecutive slices of ``(name, size)`` channels laid end to end, and the total size."""
    out, start = {}, 0
    for name, size in channels:
        out[name] = slice(start, start + size)
        start += size
    return out, start


def build_layouts(
    num_joint_vel: int, num_actions: int, num_lookahead: int, history: int
) -> Layouts:
    """Channel layouts for a robot with ``num_joint_vel`` velocity channels and ``num_actions``.

    Args:
        num_joint_vel: leg joints (12), plus the wheels on the Go2-W.
        num_actions: the same count.
        num_lookahead: number of lookahead steps.
        history: student history length H.
    """

    def sized(names: tuple[str, ...]) -> list[tuple[str, int]]:
        return [(n, CHANNELS[n].size(num_joint_vel, num_actions, num_lookahead)) for n in names]

    pool, pool_size = channel_slices(sized(POOL))
    teacher, teacher_size = channel_slices(sized(TEACHER))
    proprio_size = sum(s for _, s in sized(STUDENT_PROPRIO))
    student, _ = channel_slices(sized(STUDENT) + [(HISTORY, history * proprio_size)])
    privileged, _ = channel_slices(sized(PRIVILEGED))

    def gather(names: tuple[str, ...]) -> np.ndarray:
        return np.concatenate([np.arange(pool[n].start, pool[n].stop) for n in names])

    return Layouts(
        pool=pool,
        teacher=teacher,
        student=student,
        privileged=privileged,
        pool_size=pool_size,
        teacher_size=teacher_size,
        student_index=gather(STUDENT),
        privileged_index=gather(PRIVILEGED),
        student_proprio_index=gather(STUDENT_PROPRIO),
        history_length=history,
    )


def noise_scales(layouts: Layouts, noise_cfg: Any) -> np.ndarray:
    """A pool-sized vector of uniform-noise half-widths (0 outside the noisy channels)."""
    out = np.zeros(layouts.pool_size)
    for name, sl in layouts.pool.items():
        field = CHANNELS[name].noise
        if field is not None:
            out[sl] = getattr(noise_cfg, field)
    return out


_POOL_FNS = tuple(CHANNELS[n].fn for n in POOL)  # the order of every Layouts.pool


def compute_pool(s: BatchState, layouts: Layouts) -> Any:
    """Every channel of every robot: (N, pool_size) float64."""
    return s.xp.concat([fn(s) for fn in _POOL_FNS], axis=1)


GO2W_WHEELS = NUM_LEGS
"""The Go2-W drives one wheel per leg (joint velocity channels and actions: 12 + 4)."""


def robot_layouts(num_lookahead: int = 3, history: int = 50) -> tuple[Layouts, Layouts]:
    """The layouts of the Go2 (12 joint velocities and actions) and the Go2-W (+ 4 wheels)."""
    nj, nw = NUM_LEG_JOINTS, GO2W_WHEELS
    return (build_layouts(nj, nj, num_lookahead, history),
            build_layouts(nj + nw, nj + nw, num_lookahead, history))  # fmt: skip


def markdown_table(num_lookahead: int = 3, history: int = 50) -> str:
    """The channels as a markdown table with their teacher and student indices (Go2 / Go2-W)."""
    go2, go2w = robot_layouts(num_lookahead, history)
    return channel_table(go2, go2w, (*POOL, HISTORY), CHANNEL_DOCS)


def channel_table(
    go2: Layouts, go2w: Layouts, names: Sequence[str], docs: dict[str, tuple[str, str]]
) -> str:
    """A markdown table of ``names`` with their teacher and student indices in the Go2 / Go2-W
    layouts (one figure where both agree) and each channel's unit and meaning from ``docs``."""

    def idx(lay: dict[str, slice], lay_w: dict[str, slice], name: str) -> str:
        if name not in lay:
            return ""
        a, b = lay[name], lay_w[name]
        one = f"{a.start}" if a.stop - a.start == 1 else f"{a.start}-{a.stop - 1}"
        other = f"{b.start}" if b.stop - b.start == 1 else f"{b.start}-{b.stop - 1}"
        return one if one == other else f"{one} / {other}"

    rows = ["| channel | teacher idx | student idx | unit | meaning |", "|---" * 5 + "|"]
    for name in names:
        unit, meaning = docs[name]
        rows.append(f"| {name} | {idx(go2.teacher, go2w.teacher, name)} | "
                    f"{idx(go2.student, go2w.student, name)} | {unit} | {meaning} |")  # fmt: skip
    return "\n".join(rows)


class ObservationAssembler:
    """Builds the observations of one mode for N robots from the pool, keeping the histories.

    The history is a ring of H frames shared by all robots (every robot advances every step);
    a robot that resets fills its own H frames with its first frame.

    Args:
        layouts: the channel layouts.
        mode: ``"teacher"``, ``"student"`` or ``"dict"``.
        num_envs: N.
    """

    def __init__(self, layouts: Layouts, mode: str, num_envs: int) -> None:
        self._lay = layouts
        self._mode = mode
        h, p = layouts.history_length, len(layouts.student_proprio_index)
        self._history = np.zeros((num_envs, h, p))
        self._next = 0

    def _xp(self, pool: Any) -> Any:
        """numpy, or the namespace of a device pool (the history moves there on first use)."""
        if isinstance(pool, np.ndarray):
            return np
        xp = array_namespace(pool)
        if isinstance(self._history, np.ndarray):
            self._history = xp.asarray(self._history, dtype=pool.dtype, device=pool.device)
        return xp

    def _student(self, pool: Any, history: Any) -> Any:
        n = pool.shape[0]
        parts = (pool[:, self._lay.student_index], history.reshape(n, -1))
        if isinstance(pool, np.ndarray):
            return np.concatenate(parts, axis=1)
        return array_namespace(pool).concat(parts, axis=1)

    def _pack(self, pool: Any, student: Any) -> Any:
        lay = self._lay
        xp = np if isinstance(pool, np.ndarray) else array_namespace(pool)
        f32 = xp.float32
        if self._mode == "teacher":
            return xp.astype(pool[:, : lay.teacher_size], f32)
        if self._mode == "student":
            return xp.astype(student, f32)
        return {  # in the observation space's order (Gymnasium's Dict sorts its keys)
            "privileged": xp.astype(pool[:, lay.privileged_index], f32),
            "student": xp.astype(student, f32),
            "teacher": xp.astype(pool[:, : lay.teacher_size], f32),
        }

    def first(self, pool: np.ndarray, rows: np.ndarray) -> Any:
        """Observations of robots ``rows`` (pool rows in the same order) that start an
        episode: their first proprio frame fills their whole history."""
        if self._mode == "teacher":
            return self._pack(pool, None)
        self._xp(pool)
        proprio = pool[:, self._lay.student_proprio_index]
        self._history[rows] = proprio[:, None, :]
        return self._pack(pool, self._student(pool, self._history[rows]))

    def __call__(self, pool: np.ndarray) -> np.ndarray | dict[str, np.ndarray]:
        """Observations (float32, leading axis N) of every robot; advances the history."""
        if self._mode == "teacher":
            return self._pack(pool, None)
        xp = self._xp(pool)
        h, k = self._history, self._next
        ring = (h[:, k:], h[:, :k])
        hist = np.concatenate(ring, axis=1) if xp is np else xp.concat(ring, axis=1)
        student = self._student(pool, hist)
        if h.shape[1]:
            h[:, k] = pool[:, self._lay.student_proprio_index]
            self._next = (k + 1) % h.shape[1]
        return self._pack(pool, student)

    def subset_rows(self, obs: Any, rows: np.ndarray) -> Any:
        """``obs`` restricted to ``rows`` (dict observations key by key)."""
        if isinstance(obs, dict):
            return {k: v[rows] for k, v in obs.items()}
        return obs[rows]
