"""``mimic eureka SKILL --robot go2w``: the Eureka baseline's reward search for one skill.

The reward writer (an LLM, or the offline writer: the built-in hand-written reward with
scripted weight variations) writes ``--samples`` reward programs per iteration; each is
trained with PPO on ``Eureka{Robot}-{Skill}-v0`` for ``--train-steps`` env steps
(``--workers`` candidates at a time, each in its own process) and scored with the skill's task
fitness; the best one's reward reflection goes into the next of ``--iterations`` iterations.
Shows a progress bar per iteration, then a table (iteration, best fitness, success, tokens)
and the run folder. The best program is registered so that the env uses it from then on
(``--no-register`` to skip; an earlier registration is kept unless ``--replace``).
Where the sandbox has no seccomp layer the search is refused before any LLM call unless
``--unsafe-no-isolation`` is given.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from mimic_cli.arguments import user_path

NAME = "eureka"
HELP = "search reward programs for a skill with Eureka's loop (the baseline)"
ORDER = 40

_BACKENDS = ("offline", "anthropic")
OFFLINE_NOTE = (
    "offline backend: no LLM; the reward writer serves the built-in hand-written reward "
    "programs with scripted weight variations (the reflection is not read)"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("skill", help="built-in skill, e.g. Trot or FrontFlip")
    p.add_argument("--robot", default="go2w", help="go2 or go2w (default go2w)")
    p.add_argument("--samples", type=int, default=16, help="K, candidates per iteration (16)")
    p.add_argument("--iterations", type=int, default=5, help="N, iterations (5)")
    p.add_argument(
        "--train-steps", type=int, default=1_000_000, help="PPO env steps per candidate (1M)"
    )
    p.add_argument(
        "--backend",
        choices=_BACKENDS,
        default="anthropic",
        help="reward writer: anthropic (default; needs ANTHROPIC_API_KEY or "
        "ANTHROPIC_AUTH_TOKEN) or offline (the built-in rewards with scripted weight variations, "
        "no LLM)",
    )
    p.add_argument("--model", help="model id (default $MIMIC_MODEL or the built-in default)")
    p.add_argument(
        "--workers", type=int, help="candidates trained at once (default: the usable cores)"
    )
    p.add_argument("--num-envs", type=int, default=16, help="robots per candidate's PPO (16)")
    p.add_argument("--max-retries", type=int, default=1, help="resamples of a failed slot (1)")
    p.add_argument("--token-budget", type=int, default=0, help="stop after N tokens (0: none)")
    p.add_argument("--seed", type=int, default=0, help="training seed of every candidate")
    p.add_argument(
        "--out",
        type=user_path,
        default=Path("runs/eureka"),
        help="run folders go here (default runs/eureka)",
    )
    p.add_argument("--no-register", action="store_true", help="do not register the best program")
    p.add_argument(
        "--replace",
        "--overwrite",
        dest="replace",
        action="store_true",
        help="replace a reward program registered earlier",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument(
        "--unsafe-no-isolation",
        action="store_true",
        help="run LLM-written code even where the sandbox cannot use seccomp (not recommended)",
    )


def _check_args(args: argparse.Namespace) -> None:
    for flag, value in (
        ("--samples", args.samples),
        ("--iterations", args.iterations),
        ("--train-steps", args.train_steps),
        ("--num-envs", args.num_envs),
    ):
        if value < 1:
            raise ValueError(f"{flag} must be >= 1, got {value}")
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    if args.max_retries < 0 or args.token_budget < 0:
        raise ValueError("--max-retries and --token-budget must be >= 0")


class _Progress:
    """One progress bar per iteration over its K candidate slots."""

    def __init__(self, samples: int, max_retries: int, enabled: bool) -> None:
        self.samples, self.max_retries, self.enabled = samples, max_retries, enabled
        self.bar: Any = None

    def __call__(self, kind: str, data: dict[str, Any]) -> None:
        if kind == "iteration":
            self._close()
            if self.enabled:
                from tqdm.auto import tqdm

                from mimic_envs.progress import paced_tqdm

                i = data["iteration"]
                desc = f"iter_{i:02d} ({i + 1} of {data['of']})"
                self.bar = paced_tqdm(tqdm, total=self.samples, desc=desc, unit="candidate")
        elif kind == "candidate" and self.bar is not None:
            settled = data["ok"] or data["retry"] >= self.max_retries
            if settled:
                self.bar.update(1)
            fit = data.get("fitness") or {}
            if "value" in fit:
                self.bar.set_postfix(last_fitness=f"{fit['value']:.3f}")
        elif kind in ("iteration_done", "done"):
            self._close()

    def _close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def _table(rows: list[dict[str, Any]]) -> str:
    """One row per iteration, named by its folder in the run folder (``iter_00`` ...)."""
    from reference_gen.text_table import text_table

    cells = [("iteration", "best fitness", "success", "tokens", "failed samples")]
    for r in rows:
        best = r["best_fitness"]
        cells.append(
            (
                f"iter_{r['iteration']:02d}",
                "-" if best is None else f"{best:.4f}",
                "yes" if r["success"] else "no",
                f"{r['tokens']:,}",
                f"{r['failed']}/{r['samples']}",
            )
        )
    return text_table(cells)


def check_extras(progress: bool) -> None:
    """The candidates train with ``sb3-ppo`` (torch, stable-baselines3) and the progress bars
    are tqdm's, all of the ``[train]`` extra: a missing one is one line before the search."""
    from mimic_envs.extras import TRAIN_MODULES, require_modules

    require_modules("mimic eureka", (*TRAIN_MODULES, *(("tqdm",) if progress else ())))


def run(args: argparse.Namespace) -> int:
    from mimic_envs.envs.physics import usable_cores
    from mimic_envs.robots import normalize_name
    from reference_gen.eureka.fitness import fitness_function
    from reference_gen.eureka.ppo_trainer import PPOCandidateTrainer, env_exists, eureka_env_id
    from reference_gen.eureka.search import SearchConfig, run_search
    from reference_gen.eureka.training import TrainingBudget
    from reference_gen.sandbox import require_isolation

    _check_args(args)
    check_extras(not args.no_progress)
    robot = normalize_name(args.robot)
    fitness_function(robot, args.skill)  # unknown skill: one line listing the known ones
    # no seccomp: one line and exit 2 before any LLM call (every candidate would be refused)
    require_isolation(args.unsafe_no_isolation)
    if args.backend == "offline":
        from reference_gen.eureka.human_rewards import human_reward_skills
        from reference_gen.eureka.offline_writer import OfflineRewardWriter

        if args.skill not in human_reward_skills(robot):
            raise LookupError(
                f"the offline backend has no hand-written reward for {args.skill} on {robot}; "
                "use --backend anthropic (with ANTHROPIC_API_KEY set)"
            )
        client: Any = OfflineRewardWriter()
        print(OFFLINE_NOTE)
    else:
        from reference_gen.agents.llm import make_client, resolve_model, retry_printer

        # a missing API key: one line naming the fix; each retried API call: one stderr line
        client = make_client("anthropic", on_retry=retry_printer())
        print(f"model: {resolve_model('anthropic', args.model)}")
    env_id = eureka_env_id(robot, args.skill)
    if not env_exists(env_id):
        raise LookupError(
            f"no env {env_id} in this installation; the Eureka envs come with "
            "reference_gen.eureka's env module (update MimicAgent)"
        )
    workers = args.workers or max(1, min(args.samples, usable_cores()))
    config = SearchConfig(
        robot=robot,
        skill=args.skill,
        samples=args.samples,
        iterations=args.iterations,
        max_retries=args.max_retries,
        budget=TrainingBudget(env_steps=args.train_steps, seed=args.seed),
        workers=workers,
        model=args.model,
        token_budget=args.token_budget or None,
        out_dir=args.out,
        register=not args.no_register,
        replace=args.replace,
    )
    trainer = PPOCandidateTrainer(
        robot,
        args.skill,
        num_envs=args.num_envs,
        workers=workers,
        unsafe_no_isolation=args.unsafe_no_isolation,
    )
    print(
        f"Eureka search for {args.skill} on {robot}: {args.samples} samples x "
        f"{args.iterations} iterations, {args.train_steps:,} PPO env steps each "
        f"({args.num_envs} parallel envs), {workers} at a time"
    )
    progress = _Progress(args.samples, args.max_retries, not args.no_progress)
    result = run_search(config, client, trainer, on_event=progress)
    progress("done", {})
    print(_table(result.table()))
    if result.stopped:
        print(f"stopped early: {result.stopped}")
    best = result.best
    if best is None or best.fitness is None:
        print("no candidate was trained and scored; see the errors in the run folder")
    else:
        where = best.folder.relative_to(result.run_dir) if best.folder else "?"
        print(
            f"best: {where}, fitness {best.fitness.value:.4f} (success: "
            f"{'yes' if best.fitness.success else 'no'}); "
            f"{result.tokens['total']:,} tokens in {result.tokens.get('calls', 0)} calls"
        )
    if result.registered is not None:
        print(
            f"registered: {result.registered} ({env_id} uses it from now on; delete that file "
            "to return to the hand-written reward)"
        )
        if best is not None and best.fitness is not None and not best.fitness.success:
            print("  note: that candidate did not succeed at the skill (see its fitness above)")
    elif result.register_note:
        print(f"not registered: {result.register_note}", file=sys.stderr)
    print(f"run folder: {result.run_dir}")
    llm_failed = (result.stopped or "").startswith("llm_error")
    return 0 if best is not None and not llm_failed else 1
