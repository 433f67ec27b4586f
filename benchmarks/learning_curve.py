"""Learning curve: PPO on ``MimicGo2-Trot-v0`` for a fixed CPU budget, against baselines.

In one run this script

1. trains ``sb3-ppo`` for ``--budget-min`` minutes of wall clock (the CPU budget),
2. evaluates the trained policy, a random policy and the zero-action policy with the same
   episodes: imitation reward per step and the tracking errors E_RP ... E_AV (the paper's MSEs),
   and, for a skill with a task fitness (the Eureka baseline's, e.g. a flip's total pitch and
   upright four-wheels-down landing), whether each robot of ``--fitness-robots`` rollouts
   from the reference's first frame performs the skill, beside the reference replayed,
3. measures the training throughput (env steps/s) of every built-in trainer on the same env
   over ``--throughput-steps`` steps, on the old path (one process or env object per robot,
   the old defaults) and on the new batched env (the defaults), same network sizes, old and
   new alternating ``--repeats`` times so that a load change on a shared machine hits both
   (dagger distils the PPO policy just trained),

prints a plain-text table, writes JSON to ``benchmarks/results/`` and a plot of the
learning curve next to it. ``--throughput-only`` skips 1. and 2. (dagger's teacher is then a
PPO policy trained for a few thousand steps).

    python benchmarks/learning_curve.py [--budget-min 15] [--env-id MimicGo2-Trot-v0]
    python benchmarks/learning_curve.py --throughput-only [--repeats 3] [--trainers torchrl-ppo]
    python benchmarks/learning_curve.py --backend warp [--device cuda:0] [--warp-num-envs 4096]

``--backend warp`` measures instead ``torchrl-ppo`` on MuJoCo Warp (the whole loop on
``--device``; default ``cuda:0`` when torch sees a GPU, else Warp's CPU device) beside the same
trainer on the CPU MuJoCo backend at the same number of robots, in one run: training env
steps/s and, on a GPU, the peak GPU memory.

Every flag is checked before anything trains (the trainers, the env id, the budget and the
counts): a bad one is one ``error:`` line, exit status 2.
"""

from __future__ import annotations

import dataclasses
import math
import os
import statistics
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from _common import (
    UsageError,
    check_counts,
    parse_args,
    refuse,
    results_path,
    save_results,
    stamp_png,
)


@dataclass
class Args:
    env_id: str = "MimicGo2-Trot-v0"
    """Env to learn."""
    budget_min: float = 15.0
    """Wall-clock training budget of the PPO run, minutes."""
    episodes: int = 5
    """Evaluation episodes per policy."""
    fitness_robots: int = 8
    """Robots of the task-fitness rollouts (0 skips them)."""
    throughput_steps: int = 20_000
    """Env steps of each trainer's throughput run."""
    throughput_only: bool = False
    """Only measure the trainers' throughput (no budget run, no evaluation)."""
    repeats: int = 2
    """Throughput runs of each path, old and new alternating."""
    trainers: str = "sb3-ppo,torchrl-ppo,dagger"
    """Comma-separated trainers whose throughput is measured."""
    seed: int = 0
    """Seed of training and evaluation."""
    out: str = ""
    """Run folder (default: a temporary folder)."""
    backend: str = "mujoco"
    """``warp``: the MuJoCo Warp training throughput section instead (module docstring)."""
    device: str = ""
    """``--backend warp``: torch / Warp device (default: cuda:0 if available, else cpu)."""
    warp_num_envs: str = ""
    """``--backend warp``: comma-separated robot counts (default 4096,32768 on a GPU, 16 on
    the CPU device)."""


TRAINERS = ("sb3-ppo", "torchrl-ppo", "dagger")
"""Trainers whose throughput ``--trainers`` may name."""
BACKENDS = ("mujoco", "warp")
"""``--backend`` values."""


def check_args(args: Args) -> list[str]:
    """The trainers of ``--trainers``, after refusing flags the run cannot start with (before
    anything trains).

    Raises:
        UsageError: an unknown trainer, backend or env id, a budget that is not positive, or
            a count below 1 (``--fitness-robots``: below 0).
    """
    import gymnasium as gym

    import mimic_envs  # noqa: F401  (registers the ids)

    chosen = [n.strip() for n in args.trainers.split(",") if n.strip()]
    unknown = [n for n in chosen if n not in TRAINERS]
    if unknown:
        raise UsageError(f"--trainers: unknown {', '.join(unknown)}; known: {', '.join(TRAINERS)}")
    if args.backend not in BACKENDS:
        raise UsageError(f"--backend must be one of {', '.join(BACKENDS)}, got {args.backend!r}")
    try:
        gym.spec(args.env_id)
    except gym.error.Error as exc:
        raise UsageError(f"--env-id {args.env_id!r}: {exc}") from None
    if not args.budget_min > 0:
        raise UsageError(f"--budget-min must be > 0 minutes, got {args.budget_min:g}")
    check_counts(("--episodes", args.episodes), ("--throughput-steps", args.throughput_steps),
                 ("--repeats", args.repeats))  # fmt: skip
    check_counts(("--fitness-robots", args.fitness_robots), minimum=0)
    return chosen


def main() -> int:
    args = parse_args(Args, __doc__)
    try:
        chosen = check_args(args)
    except UsageError as exc:
        return refuse(exc)

    import gymnasium as gym

    from mimic_envs.evaluation import RandomPolicy, ZeroPolicy, evaluate_policy
    from mimic_envs.trainers import get_trainer, load_policy

    out = Path(args.out or tempfile.mkdtemp(prefix="learning_curve-"))
    print(f"run folders (policies, TensorBoard logs): {out}", flush=True)
    if args.backend == "warp":
        warp_section(args, out)
        return 0
    env = gym.make(args.env_id)
    act_dim = env.action_space.shape[0]
    env.close()

    trainer = get_trainer("sb3-ppo")
    evals: dict[str, dict] = {}
    if args.throughput_only:  # a barely trained teacher for dagger's throughput runs
        cfg = trainer.make_config(args.env_id, {"checkpoint_every": 0})
        run = trainer.train(args.env_id, cfg, out / "ppo", seed=args.seed, steps=4096,
                            progress=False, overwrite=True)  # fmt: skip
    else:
        # 1. PPO for a fixed wall-clock budget
        cfg = trainer.make_config(
            args.env_id, {"time_budget_s": args.budget_min * 60, "checkpoint_every": 0}
        )
        print(f"training sb3-ppo on {args.env_id} for {args.budget_min:g} min ...", flush=True)
        run = trainer.train(args.env_id, cfg, out / "ppo", seed=args.seed, steps=10**9,
                            progress=False, overwrite=True)  # fmt: skip

        # 2. the same evaluation for the trained policy and the baselines
        policies = {
            "ppo": load_policy(run.policy_dir),
            "random": RandomPolicy(act_dim, seed=args.seed),
            "zero": ZeroPolicy(act_dim),
        }
        for name, pol in policies.items():
            evals[name] = evaluate_policy(
                args.env_id, pol, episodes=args.episodes, robustness_episodes=0, seed=args.seed
            )
        fitness = _task_fitness(args, {"ppo": policies["ppo"]})

    # 3. throughput of every trainer, old path (a process or an env object per robot, the old
    #    defaults) and new (the batched env, the defaults), same network sizes, alternating
    paths = {
        "sb3-ppo": ({"vec_env": "subproc", "num_envs": 2, "num_steps": 1024}, {}),
        "torchrl-ppo": ({"vec_env": "serial", "num_envs": 16, "num_steps": 256}, {}),
        "dagger": ({"vec_env": "serial", "num_envs": 8, "rollout_steps": 512,
                    "teacher": str(run.policy_dir)},
                   {"teacher": str(run.policy_dir)}),
    }  # fmt: skip
    runs: dict[str, list[float]] = {}
    if args.throughput_only:
        fitness = {}
    else:
        runs["sb3-ppo (budget run)"] = [run.steps_per_second]
    for name in chosen:
        old, new = paths[name]
        for rep in range(args.repeats):
            for label, overrides in (("old", old), ("new", new)):
                key = f"{name} ({label} path)"
                sps = _throughput(name, args, overrides, out / f"tp-{name}-{label}-{rep}")
                runs.setdefault(key, []).append(sps)
                print(f"  {key:26s} run {rep + 1}: {sps:8.0f} env steps/s", flush=True)

    # report
    if evals:
        _print_evaluation(args, run, evals)
    if fitness:
        _print_fitness(args, fitness)
    load = os.getloadavg() if hasattr(os, "getloadavg") else (math.nan,) * 3
    print("\ntraining throughput (env steps/s, this machine; old path: SubprocVecEnv / SerialEnv /")
    print("envs in turn with the old defaults, new path: the batched MimicVecEnv, the defaults)")
    print(f"load average during the runs: {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} "
          f"on {os.cpu_count()} cores")  # fmt: skip
    throughput = {k: statistics.median(v) for k, v in runs.items()}
    for key, values in runs.items():
        spread = ", ".join(f"{v:.0f}" for v in values)
        print(f"  {key:26s} {throughput[key]:8.0f}   (runs: {spread})")
    ratios: dict[str, dict[str, float]] = {}
    for name in chosen:
        o, n = runs[f"{name} (old path)"], runs[f"{name} (new path)"]
        pairs = [b / a for a, b in zip(o, n, strict=True)]  # each new run over the old before it
        ratios[name] = {"median": statistics.median(pairs), "min": min(pairs), "max": max(pairs)}
        print(f"  {name:26s} new / old = {ratios[name]['median']:.2f} "
              f"(pairs {min(pairs):.2f} - {max(pairs):.2f})")  # fmt: skip

    path = results_path("learning_curve")
    plot = (
        None
        if args.throughput_only
        else _plot(out / "ppo" / "tb" / "progress.csv", args, path.with_suffix(".png"))
    )
    path = save_results(
        "learning_curve",
        dataclasses.asdict(args),
        {
            **_budget_run_figures(args, run),
            "evaluation": evals,
            "task_fitness": fitness,
            "throughput_steps_per_s": throughput,
            "throughput_runs": runs,
            "throughput_new_over_old": ratios,
            "load_average": load,
            "plot": str(plot) if plot else None,
        },
        path=path,
    )
    print(f"\nresults: {path}")
    if plot:
        print(f"plot: {plot}")
    return 0


def _budget_run_figures(args: Args, run: Any) -> dict[str, Any]:
    """The sb3-ppo run's steps and seconds: ``ppo_*``, the ``budget_min`` run's, or with
    ``--throughput-only`` ``teacher_*``, the short run that only gives dagger a teacher
    (``ppo_*`` null: no budget run happened)."""
    if args.throughput_only:
        return {"ppo_steps": None, "ppo_seconds": None,
                "teacher_steps": run.env_steps, "teacher_seconds": run.seconds}  # fmt: skip
    return {"ppo_steps": run.env_steps, "ppo_seconds": run.seconds}


def warp_section(args: Args, out: Path) -> None:
    """torchrl-ppo's training throughput on MuJoCo Warp beside the CPU backend (same N)."""
    import torch

    device = args.device or ("cuda:0" if torch.cuda.is_available() else "cpu")
    cuda = device.startswith("cuda")
    ns = [int(x) for x in (args.warp_num_envs or ("4096,32768" if cuda else "16")).split(",")]
    rows = []
    for n in ns:
        row: dict = {"num_envs": n, "device": device}
        # 24 (GPU) or 32 steps per robot per batch, 4 minibatches: massively parallel PPO's
        shape = {"num_envs": n, "num_steps": 24 if cuda else 32,
                 "minibatch_size": max(64, n * (24 if cuda else 32) // 4)}  # fmt: skip
        steps = max(args.throughput_steps, 3 * n * shape["num_steps"])
        for label, extra in (("warp", {"backend": "warp", "device": device}), ("cpu", {})):
            if cuda and label == "warp":
                torch.cuda.reset_peak_memory_stats()
            tp_args = dataclasses.replace(args, throughput_steps=steps)
            row[f"{label}_ppo_steps_per_s"] = _throughput(
                "torchrl-ppo", tp_args, {**shape, **extra}, out / f"tp-{label}-{n}"
            )
            if cuda and label == "warp":  # torch's allocator and Warp's (MuJoCo Warp's data)
                import warp as wp

                try:  # a high-water mark: N runs in increasing order, so it is this N's peak
                    warp_high = wp.get_mempool_used_mem_high(device)
                except RuntimeError:  # no CUDA memory pool: what the device has in use now
                    free, total = torch.cuda.mem_get_info(torch.device(device))
                    warp_high = total - free
                torch_high = torch.cuda.max_memory_allocated(torch.device(device))
                row["gpu_peak_memory_mib"] = (warp_high + torch_high) / 2**20
            print(f"  torchrl-ppo N={n} {label:4s}: {row[f'{label}_ppo_steps_per_s']:8.0f} "
                  "env steps/s", flush=True)  # fmt: skip
        rows.append(row)
    print(f"\ntorchrl-ppo on {args.env_id}: MuJoCo Warp on {device} beside CPU MuJoCo "
          f"({os.cpu_count()} cores), training env steps/s")  # fmt: skip
    for r in rows:
        mem = f"  peak GPU memory {r['gpu_peak_memory_mib']:.0f} MiB" if cuda else ""
        print(f"  N={r['num_envs']:6d}  warp {r['warp_ppo_steps_per_s']:8.0f}  cpu "
              f"{r['cpu_ppo_steps_per_s']:8.0f}{mem}")  # fmt: skip
    if not cuda:
        print("  (Warp's CPU device: a correctness path, not a GPU figure)")
    print(f"\nresults: {save_results('learning_curve_warp', dataclasses.asdict(args), rows)}")


def _throughput(name: str, args: Args, overrides: dict, out: Path) -> float:
    """Env steps/s of one short training run (nan when it fails, with the reason printed)."""
    from mimic_envs.trainers import get_trainer

    try:
        tr = get_trainer(name)
        cfg = tr.make_config(args.env_id, {"checkpoint_every": 0, **overrides})
        res = tr.train(args.env_id, cfg, out, seed=args.seed, steps=args.throughput_steps,
                       progress=False, overwrite=True)  # fmt: skip
        return res.steps_per_second
    except Exception as exc:
        print(f"  {name} {overrides}: failed ({type(exc).__name__}: {exc})")
        return float("nan")


def _task_fitness(args: Args, policies: dict) -> dict[str, dict]:
    """Task fitness ({policy: Fitness.to_dict() + per-robot values}) of ``policies`` and of the
    reference replayed; empty when the skill has none or ``--fitness-robots`` is 0."""
    import gymnasium as gym

    from reference_gen.eureka import reference_replay
    from reference_gen.eureka.fitness import FITNESS, evaluate_fitness
    from reference_gen.eureka.mimic_rollout import mimic_policy_rollout

    env = gym.make(args.env_id)
    core = env.unwrapped.core
    robot, reference = core.spec.name, core.reference
    env.close()
    if not args.fitness_robots or (robot, reference.skill) not in FITNESS:
        return {}
    out: dict[str, dict] = {}
    rollouts = {name: mimic_policy_rollout(pol, args.env_id, robots=args.fitness_robots,
                                           seed=args.seed)
                for name, pol in policies.items()}  # fmt: skip
    rollouts["reference replay"] = reference_replay(reference)
    for name, rollout in rollouts.items():
        fit = evaluate_fitness(rollout)
        out[name] = {**fit.to_dict(), "robots": rollout.num_robots,
                     "seconds": rollout.duration_s}  # fmt: skip
    return out


def _print_fitness(args: Args, fitness: dict[str, dict]) -> None:
    print(f"\n{args.env_id}: task fitness (the Eureka baseline's, one episode per robot from "
          "the reference's first frame)")  # fmt: skip
    for name, f in fitness.items():
        details = ", ".join(f"{k} {v:.3f}" for k, v in f["details"].items())
        print(f"  {name:17s} F {f['value']:.3f}  success {f['success_rate']:.0%} of "
              f"{f['robots']} robots over {f['seconds']:.2f} s  ({details})")  # fmt: skip


def _print_evaluation(args: Args, run, evals: dict[str, dict]) -> None:
    from mimic_envs.evaluation import TRACKING_KEYS

    print(f"\n{args.env_id}: sb3-ppo trained {run.env_steps:,} steps in {run.seconds / 60:.1f} min")
    header = (
        f"{'policy':8s} {'imit/step':>10s} "
        + " ".join(f"{k:>8s}" for k in TRACKING_KEYS)
        + f" {'ep len s':>8s} {'tracked':>8s} {'vel m/s':>8s}"
    )
    print(header)
    print("-" * len(header))
    for name, ev in evals.items():
        print(
            f"{name:8s} {ev['imitation_reward_per_step']:10.4f} "
            + " ".join(f"{ev[k]:8.4f}" for k in TRACKING_KEYS)
            + f" {ev['episode_length_s']:8.2f} {_tracked(ev):>8s}"
            + f" {ev.get('mean_velocity', float('nan')):8.3f}"
        )
    print("(errors are means over the steps each policy survived; nominal episodes end only on "
          "a fall, a divergence or their end; tracked: the share of the episode they cover, "
          "* an episode ended in a failure: not comparable with a complete one)")  # fmt: skip
    print("(units: imit/step unitless; E_RP m^2, E_RR rad^2, E_JR rad^2, E_JV (rad/s)^2, "
          "E_LV (m/s)^2, E_AV (rad/s)^2; ep len s; vel m/s)")  # fmt: skip
    print("(nan: the episode was too short to measure; gait figures need over 10 control steps)")
    print(
        f"(maximum imitation reward per step: {evals['ppo']['max_imitation_reward_per_step']:.3f})"
    )


def _tracked(ev: dict) -> str:
    """The share of the episode the E_* cover, ``*`` when an episode ended in a failure."""
    fraction = ev.get("tracked_fraction")
    if fraction is None:
        return "n/a"
    return f"{fraction:.0%}" + ("*" if ev.get("ended_in_failure") else "")


def _plot(progress_csv: Path, args: Args, path: Path) -> Path | None:
    """The learning curve of ``progress_csv`` at ``path`` (beside the results JSON)."""
    from mimic_envs.training_curves import plot_training_curves

    try:
        import matplotlib
    except ImportError:  # no figure without matplotlib
        return None

    path.parent.mkdir(parents=True, exist_ok=True)
    # plot_training_curves appends a sentence to the title: the env id on a line of its own
    # and a smaller title font keep the whole of it inside the figure
    with matplotlib.rc_context({"figure.titlesize": "medium"}):
        plot = plot_training_curves(
            progress_csv, path, f"sb3-ppo on {args.env_id}\n{args.budget_min:g} min CPU budget"
        )
    return stamp_png(plot) if plot else None


if __name__ == "__main__":
    sys.exit(main())
