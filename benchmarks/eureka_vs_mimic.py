"""MimicAgent vs Eureka: the paper's "Compute and Token Comparison" and the task fitness F.

For every skill of ``--skills``, in one run, this script

1. trains a MimicAgent policy: ``sb3-ppo`` on ``Mimic{Robot}-{Skill}-v0`` (the reference from
   the registry) for ``--budget-min`` minutes of wall clock (the CPU budget per policy);
2. runs a Eureka search (``--samples`` K x ``--iterations`` N candidates, PPO on
   ``Eureka{Robot}-{Skill}-v0``) whose candidates together get the env steps the MimicAgent
   policy trained for (each ``steps // (K N)`` rounded to whole PPO rollouts, at least
   ``--min-candidate-steps``);
3. rolls both final policies out the same way (``--rollout-robots`` robots, one episode each,
   from the start of the skill, the same seed) and scores them with the skill's task fitness F;

and reports, per skill and averaged, the paper's table rows for both methods: parallel envs,
PPO iterations (all candidates together, and per trained policy), wall clock, CPU-hours
(process CPU time of this script and its finished children, from ``getrusage``), LLM tokens
(MimicAgent: those its reference's generation used, from the reference's metadata; Eureka: the
search's), plus env steps trained and F. Writes JSON to ``benchmarks/results/`` and a plot next
to it. Every figure comes from this run. The offline backend (default) serves the hand-written
rewards with scripted variations and uses no tokens; ``--backend anthropic`` uses the LLM. The
token row says where a zero comes from (a built-in reference records no generation; the offline
writer is no LLM), and the plot marks a figure that does not exist (no generation recorded, no
fitness) "n/a" rather than drawing it as 0.

    python benchmarks/eureka_vs_mimic.py [--skills Trot,FrontFlip] [--robot go2w]
        [--budget-min 10] [--samples 16] [--iterations 5] [--backend offline]
"""

from __future__ import annotations

import dataclasses
import resource
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from _common import parse_args, save_results


@dataclass
class Args:
    skills: str = "Trot,FrontFlip"
    """Comma-separated built-in skills."""
    robot: str = "go2w"
    """go2 or go2w."""
    budget_min: float = 10.0
    """Wall-clock training budget of each MimicAgent policy, minutes."""
    samples: int = 16
    """Eureka's K, candidates per iteration."""
    iterations: int = 5
    """Eureka's N, iterations."""
    num_envs: int = 16
    """Robots simulated together in every PPO run (both methods)."""
    workers: int = 0
    """Eureka candidates trained at once (0: the usable cores)."""
    min_candidate_steps: int = 256
    """Fewest env steps a Eureka candidate trains for."""
    backend: str = "offline"
    """Eureka's reward writer: offline or anthropic."""
    rollout_robots: int = 4
    """Robots in each final policy's scoring rollout."""
    seed: int = 0
    """Training and rollout seed."""
    out: str = ""
    """Folder of the training runs (default: a temporary folder)."""


def cpu_seconds() -> float:
    """User + system CPU time of this process and its finished children, s."""
    total = 0.0
    for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN):
        ru = resource.getrusage(who)
        total += ru.ru_utime + ru.ru_stime
    return total


def fmt_wall(seconds: float) -> str:
    m, s = divmod(round(seconds), 60)
    h, m = divmod(m, 60)
    return f"{h} h {m:02d} min" if h else f"{m} min {s:02d} s"


def run_mimic(args: Args, skill: str, out: Path) -> dict[str, Any]:
    """Train the MimicAgent policy for the budget and score it with F."""
    from mimic_envs import references
    from mimic_envs.trainers import get_trainer, load_policy
    from reference_gen.eureka.fitness import evaluate_fitness
    from reference_gen.eureka.mimic_rollout import mimic_policy_rollout

    env_id = references.env_id(args.robot, skill)
    ref = references.load(args.robot, skill)
    meta = ref.meta or {}
    tokens = int((meta.get("tokens") or {}).get("total") or 0)
    trainer = get_trainer("sb3-ppo")
    cfg = trainer.make_config(
        env_id,
        {"time_budget_s": args.budget_min * 60, "checkpoint_every": 0, "num_envs": args.num_envs},
    )
    cpu0, t0 = cpu_seconds(), time.perf_counter()
    run = trainer.train(env_id, cfg, out, seed=args.seed, steps=10**9, progress=False)
    wall, cpu = time.perf_counter() - t0, cpu_seconds() - cpu0
    rollout = mimic_policy_rollout(
        load_policy(run.policy_dir), env_id, robots=args.rollout_robots, seed=args.seed + 10_000
    )
    fit = evaluate_fitness(rollout, skill)
    iters = max(1, round(run.env_steps / (cfg.num_steps * cfg.num_envs)))
    return {
        "env_id": env_id,
        "parallel_envs": cfg.num_envs,
        "ppo_iterations": iters,
        "ppo_iterations_per_policy": iters,
        "env_steps": run.env_steps,
        "wall_s": wall,
        "cpu_hours": cpu / 3600,
        "llm_tokens": tokens,
        "tokens_source": f"reference metadata ({meta.get('generator', '?')})",
        "tokens_note": mimic_tokens_note(meta),
        "fitness": fit.to_dict(),
    }


BUILTIN_NOTE = "built-in reference: no generation recorded"
"""Token note of a MimicAgent reference from the built-in library (written by hand, no LLM)."""


def mimic_tokens_note(meta: dict[str, Any]) -> str | None:
    """Why a reference's token figure is no generation's (None when it is one's)."""
    from reference_gen.library.build import GENERATOR

    if meta.get("generator") == GENERATOR:
        return BUILTIN_NOTE
    if not meta.get("tokens"):
        return "no generation recorded"
    return None


def candidate_steps(share: int, args: Args) -> int:
    """A candidate's env steps: its share rounded to whole PPO rollouts (sb3-ppo trains whole
    rollouts of ``num_steps x num_envs``, so this keeps the search's total nearest the budget), at
    least ``--min-candidate-steps``."""
    from mimic_envs.trainers import get_trainer

    num_steps = get_trainer("sb3-ppo").make_config("EurekaGo2-Trot-v0").num_steps
    rollout = num_steps * args.num_envs
    if share >= rollout:
        share = round(share / rollout) * rollout
    return max(args.min_candidate_steps, share)


def run_eureka(args: Args, skill: str, total_steps: int, out: Path) -> dict[str, Any]:
    """The Eureka search with ``total_steps`` env steps over all its candidates."""
    from mimic_envs.envs.physics import usable_cores
    from reference_gen.agents.llm import make_client
    from reference_gen.eureka.offline_writer import OfflineRewardWriter
    from reference_gen.eureka.ppo_trainer import PPOCandidateTrainer, eureka_env_id
    from reference_gen.eureka.search import SearchConfig, run_search
    from reference_gen.eureka.training import TrainingBudget

    k, n = args.samples, args.iterations
    per = candidate_steps(total_steps // (k * n), args)
    workers = args.workers or max(1, min(k, usable_cores()))
    config = SearchConfig(
        robot=args.robot,
        skill=skill,
        samples=k,
        iterations=n,
        budget=TrainingBudget(env_steps=per, seed=args.seed),
        workers=workers,
        out_dir=out,
    )
    trainer = PPOCandidateTrainer(
        args.robot, skill, num_envs=args.num_envs, workers=workers,
        rollout_robots=args.rollout_robots,
    )  # fmt: skip
    client = OfflineRewardWriter() if args.backend == "offline" else make_client("anthropic")
    cpu0, t0 = cpu_seconds(), time.perf_counter()
    result = run_search(config, client, trainer)
    wall, cpu = time.perf_counter() - t0, cpu_seconds() - cpu0
    trained = [c for it in result.iterations for c in it.candidates if c.training is not None]
    iters = sum(int(c.training.info.get("ppo_iterations") or 0) for c in trained)
    best = result.best
    return {
        "env_id": eureka_env_id(args.robot, skill),
        "parallel_envs": args.num_envs,
        "candidates_at_once": workers,
        "candidates": sum(len(it.candidates) for it in result.iterations),
        "failed": sum(it.failed for it in result.iterations),
        "steps_per_candidate": per,
        "ppo_iterations": iters,
        "ppo_iterations_per_policy": iters / max(1, len(trained)),
        "env_steps": sum(c.training.env_steps for c in trained),
        "wall_s": wall,
        "cpu_hours": cpu / 3600,
        "llm_tokens": int(result.tokens["total"]),
        "tokens_source": f"search ({args.backend} backend)",
        "tokens_note": "offline writer: no LLM" if args.backend == "offline" else None,
        "fitness": None if best is None or best.fitness is None else best.fitness.to_dict(),
        "best_iterations": [row["best_fitness"] for row in result.table()],
        "run_dir": str(result.run_dir),
    }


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


def table(eureka: dict[str, Any], mimic: dict[str, Any], title: str) -> str:
    from reference_gen.text_table import text_table

    cells = [(title, "Eureka", "MimicAgent")]
    for label, key, spec in ROWS:
        cells.append((label, *(fmt_cell(d, key, spec) for d in (eureka, mimic))))
    for label, part in (("Task fitness F", "value"), ("F success", "success")):
        row = []
        for d in (eureka, mimic):
            f = d.get("fitness")
            row.append("-" if f is None else (f"{f[part]:.4f}" if part == "value" else
                                              ("yes" if f[part] else "no")))  # fmt: skip
        cells.append((label, *row))
    return text_table(cells)


def average(rows: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {k: sum(r[k] for r in rows) / len(rows) for _, k, _ in ROWS}
    fits = [r["fitness"]["value"] for r in rows if r.get("fitness")]
    succ = [r["fitness"]["success"] for r in rows if r.get("fitness")]
    out["fitness"] = (
        {"value": sum(fits) / len(fits), "success": all(succ)} if len(fits) == len(rows) else None
    )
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
    fig.suptitle("MimicAgent vs Eureka (same env-step budget per skill)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def main() -> None:
    args = parse_args(Args, __doc__)
    import mimic_envs  # noqa: F401  (registers the ids)
    from mimic_envs.robots import normalize_name

    args = dataclasses.replace(args, robot=normalize_name(args.robot))
    skills = [s.strip() for s in args.skills.split(",") if s.strip()]
    out = Path(args.out or tempfile.mkdtemp(prefix="eureka_vs_mimic-"))
    per_skill: dict[str, Any] = {}
    for skill in skills:
        print(f"[{skill}] MimicAgent: sb3-ppo for {args.budget_min:g} min ...", flush=True)
        mimic = run_mimic(args, skill, out / "mimic" / skill)
        print(
            f"[{skill}] Eureka: {args.samples} x {args.iterations} candidates sharing "
            f"{mimic['env_steps']:,} env steps ...",
            flush=True,
        )
        eureka = run_eureka(args, skill, mimic["env_steps"], out / "eureka")
        per_skill[skill] = {"mimic": mimic, "eureka": eureka}
        print(table(eureka, mimic, f"{args.robot} {skill}") + "\n", flush=True)
    avg = {m: average([per_skill[s][m] for s in skills]) for m in ("eureka", "mimic")}
    print(table(avg["eureka"], avg["mimic"], f"average over {len(skills)} skill(s)"))
    print(
        "CPU-hours: CPU time of this script and its children (getrusage); the machine may be "
        f"shared. Eureka's reward writer: {args.backend}."
    )
    path = save_results(
        "eureka_vs_mimic", dataclasses.asdict(args), {"skills": per_skill, "average": avg}
    )
    plot = save_plot(path.with_suffix(".png"), skills, per_skill)
    print(f"results: {path}" + (f"\nplot: {plot}" if plot else ""))


if __name__ == "__main__":
    main()
