"""The demo's one-page story: ``summary.md``, headline first (``summary.png`` is drawn by
:func:`mimic_envs.training_curves.plot_training_curves`).

The headline says what a newcomer wants to know first: did the robot stay up through the
nominal episodes, at what speed against the reference's, and what happened under
randomization and pushes. Below it, every figure with its unit, a one-line definition and
what good looks like (:mod:`mimic_cli.glossary`), nominal and randomized kept apart.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from mimic_cli.glossary import FIGURES, Metric, format_value, tracking_metrics
from mimic_cli.report_text import format_unit_tests
from mimic_envs.envs.endings import FAILURES

NOMINAL_KEYS = (
    "mean_velocity",
    "velocity_error",
    "periodic_stability",
    "stance_duty",
    "cycle_duration_frames",
)
RANDOMIZED_KEYS = ("success_rate", "time_to_failure", "distance_travelled")
_RANGE_WORDS = {
    "friction_range": "friction",
    "base_mass_offset_range": "base mass",
    "link_mass_scale_range": "link masses",
    "motor_strength_range": "motor strength",
    "kp_scale_range": "PD gains",
    "kd_scale_range": "PD gains",
}
"""How the summary names :class:`~mimic_envs.envs.config.RandomizationConfig`'s ranges (a
range missing here is named after its field)."""


def randomized_quantities() -> str:
    """What the default domain randomization draws, from
    :class:`~mimic_envs.envs.config.RandomizationConfig`'s ``*_range`` fields that are on by
    default, e.g. ``"friction, base mass, link masses, motor strength, PD gains"``."""
    import dataclasses

    from mimic_envs.envs.config import RandomizationConfig

    words: list[str] = []
    for f in dataclasses.fields(RandomizationConfig):
        if not f.name.endswith("_range") or f.default is None:
            continue
        word = _RANGE_WORDS.get(f.name, f.name.removesuffix("_range").replace("_", " "))
        if word not in words:
            words.append(word)
    return ", ".join(words)


def _finite(v: Any) -> bool:
    return isinstance(v, int | float) and math.isfinite(v)


def survived(figures: dict) -> tuple[int, int]:
    """(nominal episodes that did not fail, nominal episodes)."""
    reasons = figures.get("termination_reasons") or {}
    failed = sum(int(c) for r, c in reasons.items() if r in FAILURES)
    n = int(figures.get("episodes") or sum(int(c) for c in reasons.values()))
    return n - failed, n


def one_nominal_rollout(figures: dict) -> str:
    """``"deterministic: the 3 requested episodes are one"`` when the nominal episodes asked
    for were one deterministic rollout, else ``""``."""
    _, n = survived(figures)
    if not (figures.get("nominal_deterministic") and n == 1):
        return ""
    return f"deterministic: the {figures.get('episodes_requested', n)} requested episodes are one"


def headline(figures: dict, episode_s: float = 10.0, trained_randomized: bool = False) -> str:
    """One sentence: nominal survival and speed, then survival under randomization."""
    ok, n = survived(figures)
    one_rollout = one_nominal_rollout(figures)
    if one_rollout:
        verdict = "survived" if ok else "did not survive"
        text = f"the nominal rollout {verdict} {episode_s:g} s ({one_rollout})"
    else:
        text = f"{ok}/{n} nominal episodes survived {episode_s:g} s"
    if ok < n and _finite(figures.get("episode_length_s")):
        lasted = f"{figures['episode_length_s']:.1f} s"
        text += f" (it lasted {lasted})" if n == 1 else f" (they lasted {lasted} on average)"
    if _finite(figures.get("mean_velocity")) and _finite(figures.get("commanded_velocity")):
        text += (
            f", {figures['mean_velocity']:.2f} m/s against the reference's "
            f"{figures['commanded_velocity']:.2f}"
        )
    if _finite(figures.get("success_rate")):
        m = int(figures.get("robustness_episodes") or n)
        k = round(figures["success_rate"] * m)
        text += f"; under randomization and pushes {k}/{m}"
        if k < m and not trained_randomized:
            text += " — it never trained with randomization"
    return text


def coverage_sentence(figures: dict) -> str:
    """What the nominal errors are means over, e.g. "Errors are means over the steps tracked:
    E_* over 0.12 s of 10 s (ended: fell): not comparable with a policy that completes the
    episode." """
    from mimic_envs.evaluation import tracking_coverage_note

    note = tracking_coverage_note(figures)
    return (
        f"Errors are means over the steps tracked: {note}."
        if note
        else ("Errors are means over the steps the robot survived.")
    )


def _plural(n: int, noun: str) -> str:
    return f"{n} {noun}{'s' if n != 1 else ''}"


def _nominal_runs(figures: dict, n: int, episode_s: float) -> str:
    """``"1 rollout of 10 s (deterministic: the 3 requested episodes are one)"`` or
    ``"3 episodes of 10 s"``."""
    one_rollout = one_nominal_rollout(figures)
    if one_rollout:
        return f"1 rollout of {episode_s:g} s ({one_rollout})"
    return f"{_plural(n, 'episode')} of {episode_s:g} s"


def _row(metric: Metric, value: Any, note: str = "") -> str:
    return (
        f"| {metric.label} | {format_value(value, metric)}{note} | {metric.definition} | "
        f"{metric.good} |"
    )


def write_summary_md(
    path: Path,
    *,
    env_id: str,
    prompt: str,
    robot: str,
    report: dict,
    train: Any,
    requested_steps: int,
    figures: dict,
    plot: Path | None,
    still: Path | None,
    phases: dict[str, float],
    episode_s: float = 10.0,
    still_at_s: float = 2.0,
) -> None:
    """Write the one-page summary of a demo run."""
    import os

    from mimic_envs.ground.files import write_text_atomic

    ok, n = survived(figures)
    m = int(figures.get("robustness_episodes") or 0)
    header = "| figure | value | definition | good |\n|---|---|---|---|"
    nominal = [_row(metric, figures.get(key)) for key, metric in tracking_metrics(figures)]
    mx = figures.get("max_imitation_reward_per_step")
    nominal.append(
        _row(
            FIGURES["imitation_reward_per_step"],
            figures.get("imitation_reward_per_step"),
            f" of {mx:.2f}" if _finite(mx) else "",
        )
    )
    nominal.append(_row(FIGURES["episode_length_s"], figures.get("episode_length_s")))
    if _finite(figures.get("commanded_velocity")):
        note = f" (reference {figures['commanded_velocity']:.2f} m/s)"
        nominal.append(_row(FIGURES["mean_velocity"], figures.get("mean_velocity"), note))
    nominal += [_row(FIGURES[k], figures.get(k)) for k in NOMINAL_KEYS[1:] if k in figures]
    randomized = []
    for key in RANDOMIZED_KEYS:
        if key not in figures:
            continue
        note = f" ({round(figures[key] * m)}/{m} episodes)" if key == "success_rate" else ""
        randomized.append(_row(FIGURES[key], figures.get(key), note))
    stopped = " (stopped by the time cap)" if train.env_steps < requested_steps else ""
    lines = [
        f"# MimicAgent demo: {env_id}",
        "",
        f"**{headline(figures, episode_s)}.**",
        "",
        f"Prompt: *{prompt}* ({robot}). The whole demo took {phases.get('total', 0) / 60:.1f} "
        f"min on {os.cpu_count()} CPU cores.",
        "",
    ]
    if still is not None:
        lines += [
            f"![the policy beside the reference ghost]({still.name})",
            "",
            "The trained policy (solid) and the reference it imitates (green ghost) "
            f"{still_at_s:g} s into the first nominal episode. Videos: `policy.mp4` (the same, "
            "whole episode), `reference.mp4` (the reference alone).",
            "",
        ]
    lines += [
        f"## Nominal evaluation ({ok}/{n} survived)",
        "",
        f"{_nominal_runs(figures, n, episode_s)} from the start of the reference, no "
        "randomization, no ending on pose deviation (only a fall ends one early). "
        + coverage_sentence(figures),
        "",
        header,
        *nominal,
        "",
    ]
    if randomized:
        lines += [
            f"## Randomized evaluation ({round(figures['success_rate'] * m)}/{m} survived)",
            "",
            f"{_plural(m, 'episode')} with domain randomization ({randomized_quantities()}), "
            "observation noise and random pushes. The demo trains without randomization, so "
            "expect failures here; `mimic train` (randomized by default) trains for them.",
            "",
            header,
            *randomized,
            "",
        ]
    lines += [
        f"## Training (sb3-ppo, {train.env_steps:,} steps{stopped}, {train.seconds:.0f} s, "
        f"{train.steps_per_second:.0f} steps/s)",
        "",
        "![training curves](summary.png)" if plot else "(matplotlib missing: no plot)",
        "",
        "The per-step reward can fall while the policy improves: longer episodes reach the "
        "later, harder parts of the motion that short ones never saw.",
        "",
        "## Reference unit tests",
        "",
        "```",
        format_unit_tests(report),
        "```",
        "",
        "## Time per phase",
        "",
        "| phase | s |",
        "|---|---|",
        *(f"| {k} | {v:.0f} |" for k, v in phases.items()),
        "",
        "A short CPU run only starts to track the reference; the commands printed at the end of "
        "the demo run a full-length training.",
    ]
    write_text_atomic(path, "\n".join(lines) + "\n")
