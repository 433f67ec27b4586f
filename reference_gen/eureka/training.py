"""What training one reward candidate produced, and the trainer interface the search calls.

The search (:mod:`reference_gen.eureka.search`) does not train policies itself: it calls a
:class:`CandidateTrainer`, ``train_candidate(program_source, budget) -> CandidateTraining``:
:class:`~reference_gen.eureka.ppo_trainer.PPOCandidateTrainer` (PPO on the ``Eureka…`` env),
or a fake in tests. A trainer records, at checkpoints during training, the mean episode return
and the mean per-step value of every reward component (Eureka's reward reflection reports on
them), and hands back a rollout of the final policy for the task fitness function. A trainer
reports a reward program that fails during training by raising
:class:`~reference_gen.eureka.reward_program.RewardProgramError`; any other exception is a
training failure. Both end only that candidate.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from reference_gen.eureka.rollout import Rollout

__all__ = ["CandidateTrainer", "CandidateTraining", "ComponentStats", "TrainingBudget"]


@dataclass(frozen=True)
class TrainingBudget:
    """How much training one candidate gets.

    Attributes:
        env_steps: environment steps of PPO (all parallel envs together).
        checkpoints: how many times during training the component statistics are recorded.
        seed: training seed (the search gives every candidate the same one).
    """

    env_steps: int
    checkpoints: int = 10
    seed: int = 0

    def __post_init__(self) -> None:
        if self.env_steps < 1 or self.checkpoints < 1:
            raise ValueError(
                f"a training budget needs env_steps >= 1 and checkpoints >= 1, got "
                f"env_steps={self.env_steps}, checkpoints={self.checkpoints}"
            )

    def checkpoint_steps(self) -> list[int]:
        """The env-step counts at which the checkpoints fall, evenly up to ``env_steps``."""
        return [round(self.env_steps * (i + 1) / self.checkpoints) for i in range(self.checkpoints)]


@dataclass(frozen=True)
class ComponentStats:
    """One reward component over the checkpoints: its values and their summary.

    ``trend`` is the last checkpoint's value minus the first one's.
    """

    values: tuple[float, ...]
    mean: float
    max: float
    min: float
    trend: float

    @classmethod
    def of(cls, values: list[float] | tuple[float, ...]) -> ComponentStats:
        """Summarise the values of one component at the checkpoints."""
        v = np.asarray(values, dtype=float)
        if v.size == 0:
            raise ValueError("a component needs at least one checkpoint value")
        return cls(
            tuple(v.tolist()), float(v.mean()), float(v.max()), float(v.min()), float(v[-1] - v[0])
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        return {
            "values": list(self.values),
            "mean": self.mean,
            "max": self.max,
            "min": self.min,
            "trend": self.trend,
        }


@dataclass(frozen=True)
class CandidateTraining:
    """The outcome of training one reward candidate.

    Attributes:
        checkpoints: env steps at each checkpoint, shape (C,).
        episode_return: mean episode return (of the candidate's reward) at each checkpoint.
        components: per component, its mean per-step value at each checkpoint (C values).
        final_rollout: a rollout of the final policy, scored by the task fitness function.
        env_steps: env steps actually trained.
        wall_s: training wall-clock time, s.
        info: anything else the trainer wants saved (JSON-compatible).
    """

    checkpoints: tuple[int, ...]
    episode_return: tuple[float, ...]
    components: dict[str, tuple[float, ...]]
    final_rollout: Rollout
    env_steps: int
    wall_s: float = 0.0
    info: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        c = len(self.checkpoints)
        if c == 0 or len(self.episode_return) != c:
            raise ValueError(
                f"a training record needs one episode return per checkpoint, got "
                f"{len(self.episode_return)} for {c} checkpoints"
            )
        for name, values in self.components.items():
            if len(values) != c:
                raise ValueError(f"component {name!r} has {len(values)} values for {c} checkpoints")

    def component_stats(self) -> dict[str, ComponentStats]:
        """Every component's values at the checkpoints and their mean / max / min / trend."""
        return {name: ComponentStats.of(values) for name, values in self.components.items()}

    def curve(self) -> list[dict[str, float]]:
        """The training curve: ``[{"env_steps", "episode_return"}, ...]``."""
        return [
            {"env_steps": int(s), "episode_return": float(r)}
            for s, r in zip(self.checkpoints, self.episode_return, strict=True)
        ]


class CandidateTrainer(Protocol):
    """Trains a policy on a reward program; see the module docstring for the contract."""

    def __call__(self, program_source: str, budget: TrainingBudget) -> CandidateTraining: ...
