"""The tables and the plot of ``benchmarks/eureka_vs_mimic.py``: the paper's "Compute and
Token Comparison" rows per skill and averaged, from the results that script measured."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from _common import stamp_png

BUILTIN_NOTE = "built-in reference: no generation recorded"
"""Token note of a MimicAgent reference from the built-in library (written by hand, no LLM)."""


def fmt_wall(seconds: float) -> str:
    m, s = divmod(round(seconds), 60)
    h, m = divmod(m, 60)
    return f"{h} h {m:02d} min" if h else f"{m} min {s:02d} s"


ROWS = (
    ("Parallel envs", "parallel_envs", "{:,.0f}"),
    ("PPO iterations", "ppo_iterations", "{:,.0f}"),
    ("PPO iterations / policy", "ppo_iterations_per_policy", "{:,.1f}"),
    ("Env steps", "env_steps", "{:,.0f}"),
    ("Wall clock", "wall_s", None),
    ("CPU-hours", "cpu_hours", "{:.3f}"),
    ("LLM tokens", "llm_tokens", "{:,.0f}"),
)


def fmt_cell(d: dict[str, Any], key: str, spec: str | None) -> str:
    """One method's cell of a table row; the token figure names its source when it is no
    generation's (e.g. ``0 (built-in reference: no generation recorded)``)."""
    text = fmt_wall(d[key]) if spec is None else spec.format(d[key])
    if key == "llm_tokens" and d.get("tokens_note"):
        text += f" ({d['tokens_note']})"
    return text


def fitness_cell(fitness: dict[str, Any] | None, part: str) -> str:
    """An F value (4 decimals) or success (yes / no); ``-`` without a fitness."""
    if fitness is None:
        return "-"
    if part == "value":
        return f"{fitness['value']:.4f}"
    return "yes" if fitness["success"] else "no"


def rollout_cell(d: dict[str, Any]) -> str:
    """The scoring rollout's length: ``T steps (T dt s)`` and the robots' episode lengths."""
    r = d.get("rollout")
    if not r:
        return "-"
    text = f"{r['steps']:,.0f} steps ({r['seconds']:.2f} s)"
    episodes = r.get("episode_steps")
    if episodes:
        lo, hi = min(episodes), max(episodes)
        text += f", episodes {lo}" + (f"-{hi}" if hi != lo else "") + " steps"
    return text


def table(
    eureka: dict[str, Any], mimic: dict[str, Any], title: str, *, averaged: bool = False
) -> str:
    """The comparison table of one skill (or, ``averaged``, of the averages over skills)."""
    from reference_gen.text_table import text_table

    cells = [(title, "Eureka", "MimicAgent")]
    for label, key, spec in ROWS:
        cells.append((label, *(fmt_cell(d, key, spec) for d in (eureka, mimic))))
    pair = (eureka, mimic)
    cells.append(("Task fitness F", *(fitness_cell(d.get("fitness"), "value") for d in pair)))
    success = "F success (every skill)" if averaged else "F success"
    cells.append((success, *(fitness_cell(d.get("fitness"), "success") for d in pair)))
    selection = fitness_cell(eureka.get("selection_fitness"), "value")
    cells.append(("Selection F (best of K x N)", selection, "-"))
    cells.append(("Scoring rollout", *(rollout_cell(d) for d in pair)))
    cells.append(("Scoring condition", *(condition_cell(d) for d in pair)))
    return text_table(cells)


def condition_cell(d: dict[str, Any]) -> str:
    """The scoring rollout's condition (nominal / randomized); ``-`` without a rollout."""
    return (d.get("rollout") or {}).get("condition", "-")


def _mean_fitness(rows: list[dict[str, Any]], key: str) -> dict[str, Any] | None:
    """The mean F value over skills and whether every skill succeeded (None unless every
    skill has one)."""
    fits = [r.get(key) for r in rows]
    if not fits or any(f is None for f in fits):
        return None
    return {
        "value": sum(f["value"] for f in fits) / len(fits),
        "success": all(f["success"] for f in fits),
    }


def average(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """One method's figures averaged over skills; ``fitness["success"]`` is whether every skill
    succeeded."""
    out: dict[str, Any] = {k: sum(r[k] for r in rows) / len(rows) for _, k, _ in ROWS}
    out["fitness"] = _mean_fitness(rows, "fitness")
    out["selection_fitness"] = _mean_fitness(rows, "selection_fitness")
    lengths = [r.get("rollout") for r in rows]
    out["rollout"] = (
        None
        if not lengths or any(x is None for x in lengths)
        else {k: sum(x[k] for x in lengths) / len(lengths) for k in ("steps", "seconds")}
    )
    conditions = {x.get("condition") for x in lengths if x}
    if out["rollout"] is not None and len(conditions) == 1 and None not in conditions:
        out["rollout"]["condition"] = conditions.pop()  # mixed: see per skill
    notes = {r.get("tokens_note") for r in rows}
    out["tokens_note"] = notes.pop() if len(notes) == 1 else "mixed sources, see per skill"
    return out


def plot_value(d: dict[str, Any], panel: str) -> float | None:
    """A method's figure in a plot panel, None where it does not exist (no fitness; no
    generation recorded for the tokens)."""
    if panel == "task fitness F":
        return (d.get("fitness") or {}).get("value")
    if panel == "CPU-hours":
        return d["cpu_hours"]
    recorded = d.get("tokens_note") not in (BUILTIN_NOTE, "no generation recorded")
    return d["llm_tokens"] if recorded else None


PLOT_TITLE = (
    "MimicAgent vs Eureka (Eureka's candidates share MimicAgent's env steps, rounded to whole "
    "PPO rollouts: both totals are in the table)"
)


def save_plot(path: Path, skills: list[str], per_skill: dict[str, Any]) -> Path | None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    x = range(len(skills))
    for ax, name in zip(axes, ("task fitness F", "CPU-hours", "LLM tokens"), strict=True):
        shown = []
        for j, method in enumerate(("eureka", "mimic")):
            values = [plot_value(per_skill[s][method], name) for s in skills]
            shown += [v for v in values if v is not None]
            pos = [i + 0.38 * (j - 0.5) for i in x]
            bars = ax.bar(pos, [0.0 if v is None else v for v in values], width=0.38,
                          label="Eureka" if method == "eureka" else "MimicAgent")  # fmt: skip
            labels = ["n/a" if v is None else f"{v:.3g}" for v in values]
            ax.bar_label(bars, labels=labels, fontsize=8)
        ax.set_xticks(list(x), skills)
        ax.set_title(name)
        if not any(shown):  # nothing but zeros and n/a: an axis from 0, not around 0
            ax.set_ylim(0, 1)
        ax.margins(y=0.15)
    axes[0].legend()
    fig.suptitle(PLOT_TITLE, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return stamp_png(path)
