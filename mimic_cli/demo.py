"""``mimic demo``: the whole pipeline on the embedded default, no API key needed.

prompt -> reference (offline backend: the built-in library) -> unit tests -> registry ->
short PPO run on CPU -> evaluation -> videos and a one-page summary in the output folder.
"""

from __future__ import annotations

import csv
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mimic_cli.commands.evaluate import clean
from mimic_cli.main import CommandError

DEFAULT_PROMPT = "the quadruped trots forward with a symmetric diagonal gait"


@dataclass(frozen=True)
class DemoArgs:
    """Settings of ``mimic demo`` (each has a CLI flag of the same name)."""

    out: Path = Path("mimic_demo")
    """Output folder: reference.mp4, policy.mp4, summary.png, summary.md, eval.json, run/."""
    prompt: str = DEFAULT_PROMPT
    """Skill prompt; offline, it must match a built-in skill."""
    robot: str = "go2"
    """Robot to generate the skill for."""
    steps: int = 200_000
    """PPO environment steps (about 3-4 minutes on 2 cores)."""
    seed: int = 0
    """Seed of the training run and the evaluation episodes."""
    episodes: int = 3
    """Evaluation episodes (nominal, and again with domain randomization)."""
    progress: bool = True
    """Show progress bars."""


def _step(i: int, title: str) -> None:
    print(f"\n[{i}/5] {title}", flush=True)


def run_demo(args: DemoArgs) -> dict[str, Any]:
    """Run the demo; returns the evaluation figures (also written to ``out/eval.json``)."""
    import gymnasium as gym

    from mimic_envs import references
    from mimic_envs.envs.registration import register_envs
    from mimic_envs.evaluation import TRACKING_KEYS, evaluate_policy
    from mimic_envs.trainers import get_trainer, load_policy
    from mimic_envs.video import render_reference
    from reference_gen import generate, run_unit_tests
    from reference_gen.library import match_prompt

    t_start = time.perf_counter()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    match = match_prompt(args.prompt, args.robot)
    if match is None:
        raise LookupError(
            f"the offline backend has no built-in skill for {args.prompt!r}; use a built-in "
            "prompt (see `mimic list`) or set ANTHROPIC_API_KEY and run `mimic generate`"
        )
    name = f"Demo{match.skill}"

    _step(1, f"generate a reference for {args.prompt!r} ({args.robot}, offline backend)")
    try:
        previous = references.load(args.robot, name).source
        print(f"  replacing the reference of an earlier demo run: {previous}")
    except references.ReferenceNotFoundError:
        pass
    result = generate(args.prompt, args.robot, backend="offline", name=name, overwrite=True)
    if not result.passed:
        raise CommandError(
            f"the built-in program for {match.skill} failed its unit tests ({result.stop_reason}); "
            "run `python -m reference_gen.library --check` and report a bug"
        )
    print(f"  plan + program from the built-in library, {result.loops_used} repair loop(s)")

    _step(2, "check it with the task-agnostic unit tests")
    ref = result.reference
    report = run_unit_tests(ref)  # re-checked here: the reference as saved
    print("  " + report.summary().replace("\n", "\n  "))

    _step(3, "register it as a Gymnasium env")
    register_envs()
    env_id = result.env_id
    env = gym.make(env_id)
    print(f"  {env_id}: action {env.action_space.shape}, observation {env.observation_space.shape}")
    env.close()
    print(f"  reference saved to {result.path}")
    render_reference(ref, out / "reference.mp4", width=480, height=360)
    print(f"  kinematic reference video: {out / 'reference.mp4'}")

    _step(4, f"train PPO for {args.steps:,} steps on the CPU (sb3-ppo)")
    trainer = get_trainer("sb3-ppo")
    cfg = trainer.make_config(env_id, {"checkpoint_every": 0})
    run_dir = out / "run"
    train = trainer.train(
        env_id, cfg, run_dir, seed=args.seed, steps=args.steps, progress=args.progress
    )
    sps = train.steps_per_second
    print(f"  {train.env_steps:,} steps in {train.seconds:.0f} s ({sps:.0f} steps/s)")

    _step(5, "evaluate the policy and write the summary")
    policy = load_policy(train.policy_dir)
    figures = evaluate_policy(
        env_id,
        policy,
        episodes=args.episodes,
        seed=args.seed,
        env_kwargs={"termination__episode_length_s": 10.0},
        video=out / "policy.mp4",
    )
    (out / "eval.json").write_text(json.dumps(clean(figures), indent=2))
    plot = write_summary_plot(run_dir / "tb" / "progress.csv", out / "summary.png", env_id)
    minutes = (time.perf_counter() - t_start) / 60
    write_summary_md(out / "summary.md", env_id, args, report, train, figures, plot, minutes)
    print("  tracking " + "  ".join(f"{k} {figures[k]:.3f}" for k in TRACKING_KEYS))
    print(
        f"  imitation reward per step {figures['imitation_reward_per_step']:.3f} of "
        f"{figures['max_imitation_reward_per_step']:.2f}; success rate under randomization "
        f"{figures.get('success_rate', float('nan')):.2f}"
    )
    print(
        f"\ndone in {minutes:.1f} min. Results in {out}/: summary.md, summary.png, policy.mp4, "
        "reference.mp4, eval.json, run/"
    )
    print("\nFor a full-length run (hours on a workstation; the paper trains ~10k PPO iterations):")
    run = f"runs/{name}"
    print(f"  mimic train {env_id} --trainer sb3-ppo --steps 50000000 --set n_envs=16 --out {run}")
    print(f"  mimic distill {env_id} --teacher {run}/policy --out {run}-student")
    print(f"  mimic eval {env_id} --policy {run}/policy --video {name}.mp4")
    return figures


def read_progress(path: Path) -> dict[str, list[float]]:
    """Columns of SB3's ``progress.csv`` as float lists (missing values as NaN)."""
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


def write_summary_plot(progress_csv: Path, path: Path, title: str) -> Path | None:
    """Reward and tracking errors against env steps, one PNG page."""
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
    if "charts/step_reward" in cols:
        ax.plot(steps, cols["charts/step_reward"], label="reward per step")
    imitation = [k for k in cols if k.startswith("reward/reward_")]
    if imitation:
        total = [sum(cols[k][i] for k in imitation) for i in range(len(steps))]
        ax.plot(steps, total, label="imitation terms per step")
    ax.set_title("reward per step")
    ax.legend()
    ax = axes[0, 1]
    for key, label in (
        ("charts/episode_reward", "episode return"),
        ("charts/episode_length", "episode length (steps)"),
    ):
        if key in cols:
            ax.plot(steps, cols[key], label=label)
    ax.set_title("episodes (early termination on falls and lagging)")
    ax.legend()
    for ax, keys, unit in (
        (axes[1, 0], ("err/E_RP", "err/E_JR", "err/E_RR"), "m / rad"),
        (axes[1, 1], ("err/E_LV", "err/E_AV", "err/E_JV"), "m/s / rad/s"),
    ):
        for k in keys:
            if k in cols:
                ax.plot(steps, cols[k], label=k.split("/")[1])
        ax.set_title(f"tracking error per step ({unit})")
        ax.legend()
    for ax in axes.ravel():
        ax.set_xlabel("env steps")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def write_summary_md(
    path: Path,
    env_id: str,
    args: DemoArgs,
    report,
    train,
    figures: dict,
    plot: Path | None,
    minutes: float,
) -> None:
    """The one-page summary."""
    from mimic_envs.evaluation import TRACKING_KEYS

    def f(v: Any) -> str:
        return "n/a" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.4g}"

    lines = [
        f"# MimicAgent demo: {env_id}",
        "",
        f"Prompt: *{args.prompt}* ({args.robot}); finished in {minutes:.1f} min.",
        "",
        "## Reference",
        "",
        "```",
        report.summary(),
        "```",
        "",
        "Video of the kinematic reference: `reference.mp4`.",
        "",
        f"## Training (sb3-ppo, {train.env_steps:,} steps, {train.seconds:.0f} s, "
        f"{train.steps_per_second:.0f} steps/s)",
        "",
        "![reward and tracking error against steps](summary.png)"
        if plot
        else "(matplotlib missing: no plot)",
        "",
        "## Evaluation",
        "",
        "| figure | value |",
        "|---|---|",
        *(f"| {k} | {f(figures.get(k))} |" for k in TRACKING_KEYS),
        f"| imitation reward per step | {f(figures['imitation_reward_per_step'])} "
        f"(max {f(figures['max_imitation_reward_per_step'])}) |",
        *(
            f"| {k} | {f(figures.get(k))} |"
            for k in (
                "mean_velocity",
                "velocity_error",
                "periodic_stability",
                "stance_duty",
                "cycle_duration_frames",
                "success_rate",
                "time_to_failure",
                "distance_travelled",
            )
            if k in figures
        ),
        "",
        "Policy rollout with the reference ghost: `policy.mp4`. A short CPU run only starts to "
        "track the reference; see the commands printed at the end of the demo for a full run.",
    ]
    path.write_text("\n".join(lines) + "\n")
