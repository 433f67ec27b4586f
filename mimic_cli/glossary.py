"""What each evaluation figure means: its label, unit, one-line definition and what good is.

One table for the demo summary (and anything else that prints figures to people). Tracking
errors are looked up by key: whatever ``E_*`` keys the evaluation returns are shown, each
with its definition; a key missing from the table is shown with "no definition recorded".

Two generations of tracking keys are known. Before, ``E_RP`` ... ``E_AV`` were mean error
magnitudes (m, rad, ...). When the evaluation also returns the magnitudes under their own
names (``E_RP_norm``, ``E_RR_angle``, ``E_JR_mae``, ...: the paper's convention, ``E_*`` mean
squared errors), ``E_*`` are read as mean squared errors. Edit :data:`TRACKING_MAGNITUDE` /
:data:`TRACKING_MSE` to change a definition.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Metric:
    """How to show one figure."""

    label: str
    unit: str
    """Unit as printed after the value ("" for none)."""
    definition: str
    good: str
    """What a good value looks like, e.g. "lower is better"."""
    digits: int = 2
    """Decimals when printed."""


_QUANTITIES = {
    "RP": ("root position", "m", "distance between the base position and the reference's"),
    "RR": ("root rotation", "rad", "angle between the base orientation and the reference's"),
    "JR": ("joint rotation", "rad", "leg joint angle difference from the reference, per joint"),
    "JV": ("joint velocity", "rad/s", "joint speed difference from the reference, per joint"),
    "LV": ("root linear velocity", "m/s", "base velocity difference from the reference's"),
    "AV": ("root angular velocity", "rad/s", "base angular velocity difference from the ref."),
}
TRACKING_ORDER: tuple[str, ...] = tuple(f"E_{q}" for q in _QUANTITIES)
"""The paper's order of the tracking errors."""

TRACKING_MAGNITUDE: dict[str, Metric] = {
    f"E_{q}": Metric(
        f"{name} error",
        unit,
        f"{what}; mean over the nominal steps tracked",
        "lower is better (0 = exact tracking)",
        3,
    )
    for q, (name, unit, what) in _QUANTITIES.items()
}
"""Mean error magnitudes (keys ``E_*`` today, ``E_*_norm`` under the paper's convention)."""

TRACKING_MSE: dict[str, Metric] = {
    f"E_{q}": Metric(
        f"{name} MSE",
        f"{unit}²" if "/" not in unit else f"({unit})²",
        f"the square of: {what}; mean over the nominal steps tracked",
        "lower is better (0 = exact tracking)",
        4,
    )
    for q, (name, unit, what) in _QUANTITIES.items()
}
"""Mean squared errors (keys ``E_*`` under the paper's convention)."""

FIGURES: dict[str, Metric] = {
    "imitation_reward_per_step": Metric(
        "imitation reward per step",
        "",
        "sum of the DeepMimic tracking terms of a step, mean over nominal steps",
        "higher is better (max shown beside it)",
    ),
    "episode_length_s": Metric(
        "nominal episode length",
        "s",
        "time before a fall, a divergence or the time limit (no deviation endings when nominal)",
        "the time limit = never fell",
        1,
    ),
    "mean_velocity": Metric(
        "mean forward velocity", "m/s", "mean speed along the travel direction", "the reference's"
    ),
    "velocity_error": Metric(
        "velocity error",
        "m/s",
        "mean absolute difference of forward speed from the reference's",
        "lower is better",
    ),
    "periodic_stability": Metric(
        "periodic stability",
        "",
        "mean correlation of each gait cycle's joint waveform with the mean cycle",
        "1 = every cycle identical",
    ),
    "stance_duty": Metric(
        "stance duty",
        "%",
        "time each foot is on the ground, mean over feet",
        "about 50 % for a trot",
        0,
    ),
    "cycle_duration_frames": Metric(
        "gait cycle",
        "frames",
        "control frames (20 ms) between front-left touchdowns",
        "the reference's cycle",
        1,
    ),
    "success_rate": Metric(
        "success rate (randomized)",
        "",
        "episodes that did not fall or deviate before 90 % of their steps, randomized, pushed",
        "1 = all survived",
    ),
    "time_to_failure": Metric(
        "time to failure (randomized)",
        "",
        "failure step / episode steps under randomization (1 = never failed)",
        "1",
    ),
    "distance_travelled": Metric(
        "distance travelled (randomized)",
        "",
        "base displacement from the start to the last step / the reference's travel over a "
        "full episode, capped at 1, under randomization",
        "1",
    ),
}
"""Every figure of ``mimic eval`` other than the tracking errors."""


MAGNITUDE_SUFFIXES = ("_norm", "_angle", "_mae")
"""Suffixes of the per-step magnitudes beside the paper's mean squared errors: ``E_RP_norm``,
``E_LV_norm``, ``E_AV_norm`` (mean norms), ``E_RR_angle`` (mean angle), ``E_JR_mae``,
``E_JV_mae`` (mean absolute errors)."""


def _base_key(key: str) -> str:
    for suffix in MAGNITUDE_SUFFIXES:
        if key.endswith(suffix):
            return key.removesuffix(suffix)
    return key


def tracking_metrics(figures: dict) -> list[tuple[str, Metric]]:
    """The ``E_*`` keys present in ``figures``, in the paper's order, each with its metric."""
    keys = [k for k in figures if k.startswith("E_")]
    paper = any(_base_key(k) != k for k in keys)
    rank = {k: i for i, k in enumerate(TRACKING_ORDER)}

    def order(key: str) -> tuple[int, bool, str]:
        base = _base_key(key)
        return (rank.get(base, len(rank)), base != key, key)

    out = []
    for key in sorted(keys, key=order):
        base = _base_key(key)
        table = TRACKING_MSE if paper and key == base else TRACKING_MAGNITUDE
        out.append((key, table.get(base) or Metric(key, "", "no definition recorded", "")))
    return out


def format_value(value: object, metric: Metric) -> str:
    """``value`` with the metric's decimals and unit; "n/a" for a missing or non-finite one."""
    if not isinstance(value, int | float) or value != value or value in (float("inf"),):
        return "n/a"
    unit = f" {metric.unit}" if metric.unit and metric.unit != "%" else metric.unit
    return f"{value:.{metric.digits}f}{unit}"
