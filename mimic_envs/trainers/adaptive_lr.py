"""PPO step-size schedules: ``lr_schedule`` = ``"constant"``, ``"linear"`` or ``"adaptive"``.

- ``constant``: ``learning_rate`` throughout.
- ``linear``: ``learning_rate`` annealed to zero over the run (its steps, or its time budget
  when that runs out first), as CleanRL's PPO does by default: the last updates are small, so
  the policy a run ends with is not one large step away from the one it had just before.
- ``adaptive``: the schedule of legged-robot PPO (rsl_rl, used by legged_gym, Isaac Lab and
  mjlab): after each update the step size shrinks by ``factor`` when the approximate KL between
  the rollout policy and the updated one exceeds twice ``desired_kl``, and grows by ``factor``
  below half of it. The KL of a Gaussian policy scales with 1 / std^2, so the ``desired_kl``
  of rsl_rl (0.01, at std 1) is a tight trust region at our std of 0.1: it keeps the step
  size near 2e-5 on ``MimicGo2-Trot-v0``.

:class:`StepSizeSchedule` gives the step size for the next update from the run's progress and
the KL of the last update; both PPO trainers call it once per update.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["LR_SCHEDULES", "StepSizeSchedule", "check_lr_schedule"]

LR_SCHEDULES: tuple[str, ...] = ("constant", "linear", "adaptive")
"""``lr_schedule`` values (see the module docstring)."""


def check_lr_schedule(schedule: str) -> None:
    """Refuse an ``lr_schedule`` that is not one of :data:`LR_SCHEDULES`, naming them."""
    if schedule not in LR_SCHEDULES:
        raise ValueError(f"lr_schedule must be one of {', '.join(LR_SCHEDULES)}, got "
                         f"{schedule!r}")  # fmt: skip


@dataclass
class StepSizeSchedule:
    """The step size of each PPO update (see the module docstring).

    Args:
        schedule: one of :data:`LR_SCHEDULES`.
        lr: the initial step size.
        desired_kl: the KL per update the ``adaptive`` schedule steers to.
        factor, min_lr, max_lr: the ``adaptive`` schedule's change per update and bounds.
    """

    schedule: str
    lr: float
    desired_kl: float = 0.01
    factor: float = 1.5
    min_lr: float = 1e-5
    max_lr: float = 1e-2

    def __post_init__(self) -> None:
        check_lr_schedule(self.schedule)
        self._initial = self.lr

    def next(self, progress: float, kl: float | None) -> float:
        """The step size for the next update, given the share of the run done (0 to 1) and the
        approximate KL of the last update (None or NaN: no update yet)."""
        if self.schedule == "linear":
            self.lr = self._initial * max(0.0, 1.0 - progress)
        elif self.schedule == "adaptive" and kl is not None and math.isfinite(kl):
            if kl > 2.0 * self.desired_kl:
                self.lr = max(self.min_lr, self.lr / self.factor)
            elif kl < 0.5 * self.desired_kl:
                self.lr = min(self.max_lr, self.lr * self.factor)
        return self.lr
