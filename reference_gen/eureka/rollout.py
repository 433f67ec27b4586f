"""`Rollout`: the step-view fields over an episode, shape (T, N, ...), for fitness and rewards.

A :class:`Rollout` holds T control steps of N robots: every field of
:class:`~reference_gen.eureka.step_view.StepView` with a time axis in front. Task fitness
functions (:mod:`reference_gen.eureka.fitness`) read it whole; a reward program scores it either
step by step (:meth:`Rollout.step`) or in one call over all T x N rows (:meth:`Rollout.flat`),
which gives the same numbers because a reward program is a per-row function of the step view
(it keeps no state between calls).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from reference_gen.eureka.step_view import FIELDS, StepView, _check_dt, check_arrays

__all__ = ["Rollout"]


@dataclass(frozen=True, eq=False)
class Rollout:
    """T control steps of N robots: the :class:`StepView` fields with a leading (T, N).

    Every array is read-only. ``dt`` is the control period, s; ``robot`` the registry robot
    name (``"go2"`` / ``"go2w"``), ``skill`` the skill it was made for and ``label`` what made
    it (``"reference replay"``, ``"standing still"``, ``"policy"`` ...). ``episode_steps``, when
    known (a policy rollout), is each robot's episode length in control steps: a robot whose
    episode ended before step T is held at rest where it ended for the remaining steps.

    Raises:
        ValueError: a field has the wrong shape or a non-finite value, the leading axes differ,
            or ``dt`` is not positive.
    """

    base_pos: np.ndarray
    base_quat: np.ndarray
    base_lin_vel: np.ndarray
    base_ang_vel: np.ndarray
    base_lin_vel_b: np.ndarray
    base_ang_vel_b: np.ndarray
    projected_gravity: np.ndarray
    joint_pos: np.ndarray
    joint_vel: np.ndarray
    joint_torque: np.ndarray
    default_joint_pos: np.ndarray
    wheel_vel: np.ndarray
    ee_pos: np.ndarray
    ee_pos_b: np.ndarray
    contacts: np.ndarray
    action: np.ndarray
    prev_action: np.ndarray
    time: np.ndarray
    phase: np.ndarray
    dt: float
    robot: str
    skill: str = ""
    label: str = field(default="", compare=False)
    episode_steps: tuple[int, ...] | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        arrays, _ = check_arrays({f.name: getattr(self, f.name) for f in FIELDS}, 2, "Rollout")
        for name, arr in arrays.items():
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "dt", _check_dt(self.dt, "Rollout"))
        if self.episode_steps is not None:
            steps = tuple(int(k) for k in self.episode_steps)
            if len(steps) != self.num_robots or not all(0 < k <= self.num_steps for k in steps):
                raise ValueError(
                    f"Rollout.episode_steps needs one length in 1..{self.num_steps} per robot "
                    f"({self.num_robots}), got {self.episode_steps}"
                )
            object.__setattr__(self, "episode_steps", steps)

    @property
    def num_steps(self) -> int:
        """T, the number of control steps."""
        return int(self.base_pos.shape[0])

    @property
    def num_robots(self) -> int:
        """N, the number of robots."""
        return int(self.base_pos.shape[1])

    @property
    def duration_s(self) -> float:
        """T * dt, seconds."""
        return self.num_steps * self.dt

    def length_summary(self) -> dict[str, object]:
        """How long the rollout ran: ``{"steps": T, "seconds": T dt, "episode_steps": [...]
        or None, "mean_episode_s": ... or None}`` (JSON-compatible)."""
        episodes = None if self.episode_steps is None else list(self.episode_steps)
        mean_s = None if episodes is None else sum(episodes) / len(episodes) * self.dt
        return {
            "steps": self.num_steps,
            "seconds": self.duration_s,
            "episode_steps": episodes,
            "mean_episode_s": mean_s,
        }

    def step(self, t: int) -> StepView:
        """The step view of control step ``t`` (all N robots)."""
        return StepView(**{f.name: getattr(self, f.name)[t] for f in FIELDS}, dt=self.dt)

    def flat(self, start: int = 0, stop: int | None = None) -> StepView:
        """Steps ``start:stop`` as one step view of (stop - start) * N rows, time-major.

        Row ``(t - start) * N + i`` is robot ``i`` at step ``t``.
        """
        arrays = {}
        for f in FIELDS:
            a = getattr(self, f.name)[start:stop]
            arrays[f.name] = a.reshape((a.shape[0] * a.shape[1],) + a.shape[2:])
        return StepView(**arrays, dt=self.dt)

    @classmethod
    def from_steps(
        cls, steps: Sequence[StepView], *, robot: str, skill: str = "", label: str = ""
    ) -> Rollout:
        """Stack step views (each of the same N robots) into a rollout.

        Raises:
            ValueError: no steps, or steps with different shapes or ``dt``.
        """
        if not steps:
            raise ValueError("Rollout.from_steps needs at least one step")
        dts = {s.dt for s in steps}
        if len(dts) != 1:
            raise ValueError(f"the steps have different dt values: {sorted(dts)}")
        arrays = {f.name: np.stack([getattr(s, f.name) for s in steps]) for f in FIELDS}
        return cls(**arrays, dt=steps[0].dt, robot=robot, skill=skill, label=label)
