"""Observation channels (the paper's teacher / student / privileged blocks) and their layout.

Every observation is a float32 vector of named channels; ``env.obs_layout`` maps each name to
its slice (``"dict"`` mode: one such map per key). The env computes all channels once per step
into a float64 "pool" laid out as the teacher observation followed by the two student-only
channels; the teacher observation is the front of the pool and the student and privileged
observations are gathered from it with precomputed index arrays (one ``np.take`` each).

Frames: "body" is the simulated base frame, "ref body" the reference base frame. Quaternions
are (w, x, y, z). Joint order is the robot spec's (FL, FR, RL, RR x hip, thigh, calf), then
the Go2-W wheels (FL, FR, RL, RR).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# name: (unit, meaning). Sizes depend on the robot and are set in `build_layouts`.
CHANNEL_DOCS: dict[str, tuple[str, str]] = {
    "proprio/root_quat": ("-", "base orientation quaternion, world frame (teacher)"),
    "proprio/projected_gravity": ("-", "unit gravity direction in the body frame (student)"),
    "proprio/root_ang_vel": ("rad/s", "base angular velocity, body frame"),
    "proprio/joint_pos": ("rad", "12 leg joint angles"),
    "proprio/joint_vel": ("rad/s", "leg joint velocities (+ 4 wheel velocities on Go2-W)"),
    "proprio/last_action": ("-", "previous action, after clipping"),
    "goal/root_pos_error": ("m", "reference base position minus base position, body frame"),
    "goal/ref_root_quat": ("-", "reference base quaternion, world frame (teacher)"),
    "goal/ref_projected_gravity": ("-", "gravity direction in the ref body frame (student)"),
    "goal/ref_lin_vel": ("m/s", "reference base linear velocity, ref body frame"),
    "goal/ref_ang_vel": ("rad/s", "reference base angular velocity, ref body frame"),
    "goal/ref_joint_pos": ("rad", "reference leg joint angles"),
    "goal/ref_joint_vel": ("rad/s", "reference joint velocities (+ wheel velocities)"),
    "goal/ee_error": ("m", "reference minus actual end-effector positions (4 x 3), body frame"),
    "goal/phase": ("-", "phase phi in [0, 1], sin(2 pi phi), cos(2 pi phi)"),
    "privileged/base_lin_vel": ("m/s", "base linear velocity, body frame"),
    "privileged/base_height": ("m", "base height above the floor plane"),
    "privileged/link_pos": ("m", "thigh, calf and end-effector points (3 x 4 x 3), body frame"),
    "privileged/contacts": ("-", "end-effector ground contact flags (0/1), FL, FR, RL, RR"),
    "privileged/lookahead_joint_pos": ("rad", "reference leg joint angles at each lookahead"),
    "privileged/lookahead_root_offset": (
        "m",
        "reference base minus base position at each lookahead, body frame",
    ),
    "privileged/dr_params": (
        "-",
        "domain-randomization parameters, 0 = nominal, +-1 = range "
        "ends: friction, base mass, link mass, motor strength, kp, kd; "
        "then 1 while pushes are on (7)",
    ),
    "history": ("-", "student proprio of the previous H control steps, oldest first (H x P)"),
}

GOAL_STEP = 1
"""The goal block describes the reference this many control steps ahead: the target that the
next action is rewarded against."""

NUM_DR_PARAMS = 7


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


def _slices(channels: list[tuple[str, int]]) -> tuple[dict[str, slice], int]:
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
        num_joint_vel: 12 (Go2) or 16 (Go2-W: legs + wheels).
        num_actions: 12 or 16.
        num_lookahead: number of lookahead steps.
        history: student history length H.
    """
    proprio_common = [
        ("proprio/root_ang_vel", 3),
        ("proprio/joint_pos", 12),
        ("proprio/joint_vel", num_joint_vel),
        ("proprio/last_action", num_actions),
    ]
    goal_common = [
        ("goal/ref_lin_vel", 3),
        ("goal/ref_ang_vel", 3),
        ("goal/ref_joint_pos", 12),
        ("goal/ref_joint_vel", num_joint_vel),
        ("goal/phase", 3),
        ("goal/ee_error", 12),
    ]
    privileged = [
        ("privileged/base_lin_vel", 3),
        ("privileged/link_pos", 36),
        ("privileged/base_height", 1),
        ("privileged/contacts", 4),
        ("privileged/lookahead_root_offset", 3 * num_lookahead),
        ("privileged/lookahead_joint_pos", 12 * num_lookahead),
        ("privileged/dr_params", NUM_DR_PARAMS),
    ]
    teacher = (
        [("proprio/root_quat", 4), *proprio_common]
        + [("goal/root_pos_error", 3), ("goal/ref_root_quat", 4), *goal_common]
        + privileged
    )
    extra = [("proprio/projected_gravity", 3), ("goal/ref_projected_gravity", 3)]
    pool, pool_size = _slices(teacher + extra)
    teacher_sl, teacher_size = _slices(teacher)
    student_proprio = [("proprio/projected_gravity", 3), *proprio_common]
    student_goal = [("goal/ref_projected_gravity", 3), *goal_common]
    proprio_size = sum(s for _, s in student_proprio)
    student_sl, _ = _slices(student_proprio + student_goal + [("history", history * proprio_size)])
    priv_sl, _ = _slices(privileged)

    def gather(channels: list[tuple[str, int]]) -> np.ndarray:
        return np.concatenate([np.arange(pool[n].start, pool[n].stop) for n, _ in channels])

    return Layouts(
        pool=pool,
        teacher=teacher_sl,
        student=student_sl,
        privileged=priv_sl,
        pool_size=pool_size,
        teacher_size=teacher_size,
        student_index=gather(student_proprio + student_goal),
        privileged_index=gather(privileged),
        student_proprio_index=gather(student_proprio),
        history_length=history,
    )


def noise_scales(layouts: Layouts, scales: dict[str, float]) -> np.ndarray:
    """A pool-sized vector of uniform-noise half-widths (0 outside the noisy channels).

    Args:
        scales: half-width per proprio channel name (``"proprio/joint_pos"``, ...).
    """
    out = np.zeros(layouts.pool_size)
    for name, s in scales.items():
        out[layouts.pool[name]] = s
    return out


def layout_table(layout: dict[str, slice]) -> str:
    """A plain-text table of a layout (index range, size, unit, meaning) for docs and logs."""
    rows = []
    for name, sl in layout.items():
        unit, meaning = CHANNEL_DOCS.get(name, ("-", ""))
        rows.append(
            f"{sl.start:5d}-{sl.stop - 1:<5d} {sl.stop - sl.start:5d}  {name:36s} {unit:6s} "
            + meaning
        )
    return "\n".join(rows)


class ObservationAssembler:
    """Builds the observation of one mode from the pool, keeping the student's history.

    Args:
        layouts: the channel layouts.
        mode: ``"teacher"``, ``"student"`` or ``"dict"``.
    """

    def __init__(self, layouts: Layouts, mode: str) -> None:
        self._lay = layouts
        self._mode = mode
        self._history = np.zeros((layouts.history_length, len(layouts.student_proprio_index)))
        self._next = 0
        self._fresh = True

    def reset(self) -> None:
        """A new episode: the next frame fills the whole history."""
        self._fresh = True

    def __call__(self, pool: np.ndarray) -> np.ndarray | dict[str, np.ndarray]:
        """The observation (float32) for the current pool; advances the history by one."""
        lay = self._lay
        if self._mode == "teacher":
            return pool[: lay.teacher_size].astype(np.float32)
        proprio = pool[lay.student_proprio_index]
        h = self._history
        if self._fresh:
            h[:] = proprio
            self._next, self._fresh = 0, False
        k = self._next
        student = np.concatenate((pool[lay.student_index], h[k:].ravel(), h[:k].ravel()))
        if len(h):
            h[k] = proprio
            self._next = (k + 1) % len(h)
        student = student.astype(np.float32)
        if self._mode == "student":
            return student
        return {
            "teacher": pool[: lay.teacher_size].astype(np.float32),
            "student": student,
            "privileged": pool[lay.privileged_index].astype(np.float32),
        }
