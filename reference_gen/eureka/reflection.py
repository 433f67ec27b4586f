"""Reward reflection: the feedback on a trained candidate that goes into the next request.

Eureka's reflection tells the LLM, for the best candidate of an iteration, the task fitness
and success and, for every reward component, its values at the training checkpoints with
their maximum, mean and minimum, so that it can rescale, rewrite or drop terms. Ours adds each
component's trend (last checkpoint minus first) and the episode-return curve.
"""

from __future__ import annotations

from reference_gen.eureka.fitness import Fitness
from reference_gen.eureka.training import CandidateTraining, ComponentStats

__all__ = ["reflection_text"]

_MAX_VALUES = 10  # values per component shown in the text (evenly spaced checkpoints)


def _fmt(x: float) -> str:
    return f"{x:.4g}"


def _thin(values: tuple[float, ...]) -> list[float]:
    if len(values) <= _MAX_VALUES:
        return list(values)
    step = (len(values) - 1) / (_MAX_VALUES - 1)
    return [values[round(i * step)] for i in range(_MAX_VALUES)]


def _trend_word(stats: ComponentStats) -> str:
    span = max(abs(stats.max), abs(stats.min), 1e-12)
    if abs(stats.trend) < 0.05 * span:
        return "flat"
    return "rising" if stats.trend > 0 else "falling"


def reflection_text(training: CandidateTraining, fitness: Fitness) -> str:
    """The feedback text on one trained candidate (what :file:`reward_reflection.md` holds).

    One line for the task fitness and success, one for the episode return, and one per
    reward component: its values at the checkpoints, then max, mean, min and trend.
    """
    details = ", ".join(f"{k} {_fmt(v)}" for k, v in fitness.details.items())
    lines = [
        f"task fitness: {_fmt(fitness.value)} (success: {'yes' if fitness.success else 'no'}, "
        f"success rate {fitness.success_rate:.2f}" + (f"; {details}" if details else "") + ")",
        _stats_line("episode_return", ComponentStats.of(training.episode_return)),
    ]
    for name, stats in training.component_stats().items():
        lines.append(_stats_line(name, stats))
    return "\n".join(lines)


def _stats_line(name: str, stats: ComponentStats) -> str:
    values = ", ".join(_fmt(v) for v in _thin(stats.values))
    return (
        f"{name}: [{values}], max {_fmt(stats.max)}, mean {_fmt(stats.mean)}, min "
        f"{_fmt(stats.min)}, trend {_fmt(stats.trend)} ({_trend_word(stats)})"
    )
