"""Learning curve: PPO on ``MimicGo2-Trot-v0`` for a fixed CPU budget, against baselines.

In one run this script

1. trains ``sb3-ppo`` for ``--budget-min`` minutes of wall clock (the CPU budget),
2. evaluates the trained policy, a random policy and the zero-action policy with the same
   episodes: imitation reward per step and the tracking errors E_RP ... E_AV (the paper's MSEs),
3. measures the training throughput (env steps/s) of every built-in trainer on the same env
   over ``--throughput-steps`` steps, on the old path (one process or env object per robot)
   and on the new batched env (dagger distils the PPO policy just trained),

prints a plain-text table, writes JSON to ``benchmarks/results/`` and a plot of the
learning curve next to it.

    python benchmarks/learning_curve.py [--budget-min 15] [--env-id MimicGo2-Trot-v0]
"""

from __future__ import annotations

import dataclasses
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from _common import RESULTS_DIR, parse_args, save_results


@dataclass
class Args:
    env_id: str = "MimicGo2-Trot-v0"
    """Env to learn."""
    budget_min: float = 15.0
    """Wall-clock training budget of the PPO run, minutes."""
    episodes: int = 5
    """Evaluation episodes per policy."""
    throughput_steps: int = 20_000
    """Env steps of each trainer's throughput run."""
    seed: int = 0
    """Seed of training and evaluation."""
    out: str = ""
    """Run folder (default: a temporary folder)."""


def main() -> None:
    args = parse_args(Args, __doc__)

    import gymnasium as gym

    import mimic_envs  # noqa: F401
    from mimic_envs.evaluation import TRACKING_KEYS, RandomPolicy, ZeroPolicy, evaluate_policy
    from mimic_envs.trainers import get_trainer, load_policy

    out = Path(args.out or tempfile.mkdtemp(prefix="learning_curve-"))
    env = gym.make(args.env_id)
    act_dim = env.action_space.shape[0]
    env.close()

    # 1. PPO for a fixed wall-clock budget
    trainer = get_trainer("sb3-ppo")
    cfg = trainer.make_config(
        args.env_id, {"time_budget_s": args.budget_min * 60, "checkpoint_every": 0}
    )
    print(f"training sb3-ppo on {args.env_id} for {args.budget_min:g} min ...", flush=True)
    run = trainer.train(args.env_id, cfg, out / "ppo", seed=args.seed, steps=10**9, progress=False)

    # 2. the same evaluation for the trained policy and the baselines
    policies = {
        "ppo": load_policy(run.policy_dir),
        "random": RandomPolicy(act_dim, seed=args.seed),
        "zero": ZeroPolicy(act_dim),
    }
    evals = {}
    for name, pol in policies.items():
        evals[name] = evaluate_policy(
            args.env_id, pol, episodes=args.episodes, robustness_episodes=0, seed=args.seed
        )

    # 3. throughput of every trainer, old path (a process or an env object per robot) and new
    #    (the batched env), same network sizes, measured one after the other in this run
    throughput: dict[str, float] = {"sb3-ppo (budget run)": run.steps_per_second}
    paths = {
        "sb3-ppo": ({"vec_env": "subproc", "n_envs": 2, "n_steps": 1024}, {}),
        "torchrl-ppo": ({"vec_env": "serial"}, {}),
        "dagger": ({"vec_env": "serial", "teacher": str(run.policy_dir)},
                   {"teacher": str(run.policy_dir)}),
    }  # fmt: skip
    for name, (old, new) in paths.items():
        for label, overrides in (("old", old), ("new", new)):
            key = f"{name} ({label} path)"
            try:
                tr = get_trainer(name)
                res = tr.train(
                    args.env_id,
                    tr.make_config(args.env_id, {"checkpoint_every": 0, **overrides}),
                    out / f"tp-{name}-{label}",
                    seed=args.seed,
                    steps=args.throughput_steps,
                    progress=False,
                )
                throughput[key] = res.steps_per_second
            except Exception as exc:
                throughput[key] = float("nan")
                print(f"  {key}: failed ({type(exc).__name__}: {exc})")

    # report
    print(f"\n{args.env_id}: sb3-ppo trained {run.env_steps:,} steps in {run.seconds / 60:.1f} min")
    header = (
        f"{'policy':8s} {'imit/step':>10s} "
        + " ".join(f"{k:>8s}" for k in TRACKING_KEYS)
        + f" {'ep len s':>8s} {'vel m/s':>8s}"
    )
    print(header)
    print("-" * len(header))
    for name, ev in evals.items():
        print(
            f"{name:8s} {ev['imitation_reward_per_step']:10.4f} "
            + " ".join(f"{ev[k]:8.4f}" for k in TRACKING_KEYS)
            + f" {ev['episode_length_s']:8.2f} {ev.get('mean_velocity', float('nan')):8.3f}"
        )
    print("(errors are means over the steps each policy survived; episodes end on a fall)")
    print(
        f"(maximum imitation reward per step: {evals['ppo']['max_imitation_reward_per_step']:.3f})"
    )
    print("\ntraining throughput (env steps/s, this machine; old path: SubprocVecEnv / SerialEnv /")
    print("envs in turn, new path: the batched MimicVecEnv)")
    for name, sps in throughput.items():
        print(f"  {name:26s} {sps:10.0f}")
    for name in paths:
        o, n = throughput[f"{name} (old path)"], throughput[f"{name} (new path)"]
        print(f"  {name:26s} new / old = {n / o:.2f}")

    plot = _plot(out / "ppo" / "tb" / "progress.csv", args)
    path = save_results(
        "learning_curve",
        dataclasses.asdict(args),
        {
            "ppo_steps": run.env_steps,
            "ppo_seconds": run.seconds,
            "evaluation": evals,
            "throughput_steps_per_s": throughput,
            "plot": str(plot) if plot else None,
        },
    )
    print(f"\nresults: {path}")


def _plot(progress_csv: Path, args: Args) -> Path | None:
    from mimic_envs.training_curves import plot_training_curves

    RESULTS_DIR.mkdir(parents=True, exist_ok=True)
    return plot_training_curves(
        progress_csv,
        RESULTS_DIR / f"learning_curve-{time.strftime('%Y%m%d-%H%M%S')}.png",
        f"sb3-ppo on {args.env_id}, {args.budget_min:g} min CPU budget",
    )


if __name__ == "__main__":
    main()
