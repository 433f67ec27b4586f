"""Reward reflection: the feedback on a trained candidate that goes into the next request.

Eureka's reflection tells the LLM, for the best candidate of an iteration, the task fitness
and success and, for every reward component, its values at the training checkpoints with
their maximum, mean and minimum, so that it can rescale, rewrite or drop terms. Ours adds each
component's trend (last checkpoint minus first) and the episode-return curve. The episode
return of a checkpoint at which no episode had finished yet is only the return so far of the
running episodes: such checkpoints are left out of the episode-return line, and when no episode
finished at all the line says that its values are returns so far.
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
        _return_line(training.episode_return, training.info.get("episodes")),
    ]
    for name, stats in training.component_stats().items():
        lines.append(_stats_line(name, stats))
    return "\n".join(lines)


def _return_line(returns: tuple[float, ...], episodes: object) -> str:
    """The episode-return line over the checkpoints at which an episode had finished
    (``episodes``: episodes finished per checkpoint, when the trainer recorded them)."""
    counts = episodes if isinstance(episodes, (list, tuple)) else None
    if counts is None or len(counts) != len(returns):
        return _stats_line("episode_return", ComponentStats.of(returns))
    finished = tuple(r for r, n in zip(returns, counts, strict=True) if n)
    if not finished:
        return (
            _stats_line("episode_return", ComponentStats.of(returns))
            + "; no episode had finished at any checkpoint: these are returns so far of the "
            "running episodes"
        )
    line = _stats_line("episode_return", ComponentStats.of(finished))
    left_out = len(returns) - len(finished)
    if left_out:
        line += f"; {left_out} checkpoint(s) without a finished episode left out"
    return line


def _stats_line(name: str, stats: ComponentStats) -> str:
    values = ", ".join(_fmt(v) for v in _thin(stats.values))
    return (
        f"{name}: [{values}], max {_fmt(stats.max)}, mean {_fmt(stats.mean)}, min "
        f"{_fmt(stats.min)}, trend {_fmt(stats.trend)} ({_trend_word(stats)})"
    )
