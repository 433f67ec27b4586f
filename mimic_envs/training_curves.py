"""The training-curve figure: four panels of a trainer's ``progress.csv`` against env steps.

Every built-in trainer writes ``<run>/tb/progress.csv`` (sb3-ppo through SB3's CSV logger,
torchrl-ppo and dagger through :meth:`~mimic_envs.trainers.run_folder.RunFolder.log`; one row
per update, columns named as in TensorBoard: ``time/total_timesteps`` (env steps),
``charts/episode_length``, ``reward/reward_*``, ``err/E_*``, ...). :func:`plot_training_curves`
draws it for ``mimic demo``'s ``summary.png`` and for ``benchmarks/learning_curve.py``; each
panel says what good looks like.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

CONTROL_DT = 0.02
"""Control period of the envs, s (episode lengths are logged in control steps)."""


def read_progress(path: Path) -> dict[str, list[float]]:
    """Columns of the trainer's ``progress.csv`` as float lists (missing values as NaN)."""
    cols: dict[str, list[float]] = {}
    if not path.is_file():
        return cols
    with path.open() as fh:
        for row in csv.DictReader(fh):
            for k, v in row.items():
                try:
                    cols.setdefault(k, []).append(float(v) if v not in ("", None) else math.nan)
                except ValueError:
                    cols.setdefault(k, []).append(math.nan)
    return cols


def plot_training_curves(
    progress_csv: Path, path: Path, title: str, time_limit_s: float = 20.0
) -> Path | None:
    """Write the four training panels of ``progress_csv`` to ``path`` (PNG).

    Returns ``path``, or None when matplotlib is not installed or the file has no
    ``time/total_timesteps`` column (nothing to plot against).
    """
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    cols = read_progress(progress_csv)
    steps = cols.get("time/total_timesteps")
    if not steps:
        return None
    fig, axes = plt.subplots(2, 2, figsize=(12, 7.5))

    ax = axes[0, 0]
    if "charts/episode_length" in cols:
        ax.plot(steps, [v * CONTROL_DT for v in cols["charts/episode_length"]], color="C0")
    ax.axhline(time_limit_s, color="grey", ls="--", lw=1, label=f"time limit {time_limit_s:g} s")
    ax.set_ylim(bottom=0)
    ax.set_ylabel("s")
    ax.set_title("Episode length — good: rises to the time limit (no falls)")
    ax.legend(loc="upper left")

    ax = axes[0, 1]
    if "charts/episode_reward" in cols:
        ax.plot(steps, cols["charts/episode_reward"], color="C1")
    ax.set_ylabel("sum of rewards")
    ax.set_title("Episode return — good: rises (more steps, each well tracked)")

    ax = axes[1, 0]
    imitation = [k for k in cols if k.startswith("reward/reward_")]
    if imitation:
        total = [sum(cols[k][i] for k in imitation) for i in range(len(steps))]
        ax.plot(steps, total, color="C2", label="imitation terms")
    if "charts/step_reward" in cols:
        ax.plot(steps, cols["charts/step_reward"], color="C3", lw=1, label="total (with costs)")
    ax.axhline(1.0, color="grey", ls="--", lw=1, label="max imitation 1.0")
    ax.set_title("Reward per step — good: high; may dip as episodes lengthen")
    ax.legend(loc="lower left")

    ax = axes[1, 1]
    from mimic_envs.evaluation import PER_STEP_KEYS  # the per-step names of mimic eval

    errors = sorted(k for k in cols if k.startswith("err/"))
    for k in errors:
        name = k.split("/", 1)[1]
        ax.plot(steps, cols[k], label=PER_STEP_KEYS.get(name, name))
    if errors:
        ax.set_yscale("log")
        ax.legend(loc="best", ncol=3, fontsize=8)
    ax.set_title("Tracking errors per survived step — good: low")
    ax.set_ylabel("m, rad, m/s, rad/s (log)")

    for ax in axes.ravel():
        ax.set_xlabel("env steps")
        ax.grid(alpha=0.3)
    fig.suptitle(
        f"{title}: training\nerrors and per-step reward average over the steps survived, so "
        "they can worsen while episodes get longer",
        fontsize=11,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
