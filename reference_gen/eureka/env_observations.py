"""The observations of the ``Eureka…`` envs: proprioception, the skill clock and the command.

Eureka's policies never see the reference, so these observations have none of the Mimic envs'
goal channels (reference pose, velocities, joint angles, end-effector errors) nor the
privileged lookahead rows: only what the robot senses, the skill's clock, and the task's
command where the skill has one. The proprio and privileged channels are the Mimic envs' own
(:data:`mimic_envs.envs.observations.CHANNELS`, same functions, units and noise); the task
channels are new:

* ``task/phase`` (3): phi, sin 2 pi phi, cos 2 pi phi of the skill clock phi in [0, 1] (time /
  skill duration, wrapped for cyclic skills, held at 1 at the end), as a cyclic-gait policy
  in legged_gym gets its gait clock;
* ``task/time`` (1): seconds since the episode started;
* ``task/command`` (3, only skills with a command): the target body-frame forward and left
  velocity (m/s) and yaw rate (rad/s), the mean of the skill's reference over one cycle. A
  skill has a command when its reference is cyclic and moves (mean planar speed or yaw rate
  above :data:`COMMAND_THRESHOLD`): trot, bound, the crab scuttle, ...; one-off skills (flips,
  handstands) have none.

The teacher, student and dict modes are the Mimic envs': teacher = proprio (orientation as a
quaternion) + task + privileged; student = proprio (orientation as projected gravity) + task +
a history of the student proprio frames; dict = both plus the privileged block.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from mimic_envs.envs.batch_state import BatchState
from mimic_envs.envs.observations import (
    CHANNELS,
    HISTORY,
    HISTORY_DOC,
    Layouts,
    channel_slices,
    channel_table,
)
from mimic_envs.envs.reference_track import ReferenceTrack

__all__ = [
    "COMMAND_THRESHOLD",
    "EUREKA_CHANNEL_DOCS",
    "EurekaObservation",
    "command_of",
    "markdown_table",
]

COMMAND_THRESHOLD = 0.05
"""A cyclic skill whose mean speed (m/s) or yaw rate (rad/s) exceeds this has a command."""

_PROPRIO = ("proprio/root_ang_vel", "proprio/joint_pos", "proprio/joint_vel",
            "proprio/last_action")  # fmt: skip
_PRIVILEGED = ("privileged/base_lin_vel", "privileged/link_pos", "privileged/base_height",
               "privileged/contacts", "privileged/dr_params")  # fmt: skip
_TASK_DOCS = {
    "task/phase": (3, "-", "skill clock phi, sin 2 pi phi, cos 2 pi phi"),
    "task/time": (1, "s", "time since the episode started"),
    "task/command": (
        3,
        "m/s, rad/s",
        "target forward, left velocity (body) and yaw rate (skills with a command)",
    ),
}
EUREKA_CHANNEL_DOCS: dict[str, tuple[str, str]] = {
    **{n: (CHANNELS[n].unit, CHANNELS[n].meaning) for n in (
        "proprio/root_quat", "proprio/projected_gravity", *_PROPRIO, *_PRIVILEGED)},
    **{n: (unit, meaning) for n, (_, unit, meaning) in _TASK_DOCS.items()},
    HISTORY: HISTORY_DOC,
}  # fmt: skip
"""name -> (unit, meaning) of every channel of the Eureka observations."""


def command_of(track: ReferenceTrack) -> np.ndarray | None:
    """The skill's command (forward m/s, left m/s, yaw rate rad/s) or ``None`` (no command).

    The mean of the reference's body-frame velocity and yaw rate over one pass, for a cyclic
    reference that moves; ``None`` for a non-cyclic one or one that stays in place.
    """
    if not track.cyclic:
        return None
    n = track.num_steps
    command = np.array([*track.lin_vel_body[:n, :2].mean(axis=0), track.ang_vel_body[:n, 2].mean()])
    if np.hypot(command[0], command[1]) <= COMMAND_THRESHOLD and abs(command[2]) <= (
        COMMAND_THRESHOLD
    ):
        return None
    return command


@dataclass(frozen=True)
class _Task:
    """What the task channels read besides the state: the rows' clock, time and command."""

    phase_features: np.ndarray  # (N, 3)
    time: np.ndarray  # (N,)
    command: np.ndarray | None  # (3,)


class EurekaObservation:
    """Channel layouts, noise scales and the pool computation of one Eureka env.

    Args:
        num_joint_vel: joint velocity channels (12 Go2, 16 Go2-W), also the action size.
        history: the student's history length H.
        has_command: the skill has a command (adds ``task/command``).
    """

    def __init__(self, num_joint_vel: int, history: int, has_command: bool) -> None:
        nj = na = num_joint_vel
        task = ["task/phase", "task/time"] + (["task/command"] if has_command else [])
        self.teacher_names = ("proprio/root_quat", *_PROPRIO, *task, *_PRIVILEGED)
        self.proprio_names = ("proprio/projected_gravity", *_PROPRIO)
        self.student_names = (*self.proprio_names, *task)
        self.pool_names = (*self.teacher_names, "proprio/projected_gravity")

        def size(name: str) -> int:
            if name in _TASK_DOCS:
                return _TASK_DOCS[name][0]
            return CHANNELS[name].size(nj, na, 0)

        def sized(names: tuple[str, ...]) -> list[tuple[str, int]]:
            return [(n, size(n)) for n in names]

        pool, pool_size = channel_slices(sized(self.pool_names))
        teacher, teacher_size = channel_slices(sized(self.teacher_names))
        proprio_size = sum(s for _, s in sized(self.proprio_names))
        student, _ = channel_slices(sized(self.student_names) + [(HISTORY, history * proprio_size)])
        privileged, _ = channel_slices(sized(_PRIVILEGED))

        def gather(names: tuple[str, ...]) -> np.ndarray:
            return np.concatenate([np.arange(pool[n].start, pool[n].stop) for n in names])

        self.layouts = Layouts(
            pool=pool,
            teacher=teacher,
            student=student,
            privileged=privileged,
            pool_size=pool_size,
            teacher_size=teacher_size,
            student_index=gather(self.student_names),
            privileged_index=gather(_PRIVILEGED),
            student_proprio_index=gather(self.proprio_names),
            history_length=history,
        )
        fns: list[Callable[[BatchState, _Task], Any]] = []
        for name in self.pool_names:
            if name == "task/phase":
                fns.append(lambda s, t: t.phase_features)
            elif name == "task/time":
                fns.append(lambda s, t: t.time[:, None])
            elif name == "task/command":
                fns.append(lambda s, t: np.broadcast_to(t.command, (len(t.time), 3)))
            else:
                fn = CHANNELS[name].fn
                fns.append(lambda s, t, fn=fn: fn(s))
        self._fns = tuple(fns)

    def noise_scales(self, noise_cfg: Any) -> np.ndarray:
        """A pool-sized vector of uniform-noise half-widths (the Mimic envs' proprio noise)."""
        out = np.zeros(self.layouts.pool_size)
        for name, sl in self.layouts.pool.items():
            field = CHANNELS[name].noise if name in CHANNELS else None
            if field is not None:
                out[sl] = getattr(noise_cfg, field)
        return out

    def pool(
        self,
        s: BatchState,
        phase_features: np.ndarray,
        time: np.ndarray,
        command: np.ndarray | None,
    ) -> np.ndarray:
        """Every channel of the rows of ``s``: (N, pool size) float64."""
        task = _Task(phase_features, time, command)
        return np.concatenate([fn(s, task) for fn in self._fns], axis=1)


def markdown_table(history: int = 50) -> str:
    """The channels with their teacher and student indices, Go2 / Go2-W, with a command.

    Without a command (one-off skills) the ``task/command`` row is absent and the channels
    after it move 3 places down.
    """
    go2, go2w = EurekaObservation(12, history, True), EurekaObservation(16, history, True)
    names = (*go2.pool_names, HISTORY)
    return channel_table(go2.layouts, go2w.layouts, names, EUREKA_CHANNEL_DOCS)
