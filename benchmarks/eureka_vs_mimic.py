"""MimicAgent vs Eureka: the paper's "Compute and Token Comparison" and the task fitness F.

For every skill of ``--skills``, in one run, this script

1. trains a MimicAgent policy: ``sb3-ppo`` on ``Mimic{Robot}-{Skill}-v0`` (the reference from
   the registry) for ``--budget-min`` minutes of wall clock (the CPU budget per policy);
2. runs a Eureka search (``--samples`` K x ``--iterations`` N candidates, PPO on
   ``Eureka{Robot}-{Skill}-v0``) whose candidates share the env steps the MimicAgent policy
   trained for (each ``steps // (K N)`` rounded to whole PPO rollouts, at least
   ``--min-candidate-steps``, so Eureka's total can differ: the table shows both totals); the
   search picks its best candidate by F on one rollout of every candidate's policy;
3. rolls both final policies out the same way and scores them with the skill's task fitness F:
   ``--rollout-robots`` robots, one episode each, from the start of the skill, on the same
   fresh seed (one neither training nor the search's selection used), every episode ending
   only on a fall, a divergence or the time limit (the Mimic env's terminations on deviation
   from the reference are off, as in the Eureka envs). Eureka's F is its best candidate's
   policy on that fresh rollout; the selection F (the best of K x N, biased upward) is a
   separate row. The scoring rollout is nominal (no domain randomization, no observation
   noise) unless ``--randomize``: then both methods' rollouts have randomization, observation
   noise and pushes on (``mimic eval``'s randomized condition). Nominal, a policy's rollout
   does not depend on the seed, so Eureka's fresh F equals its selection F; randomized, it
   does. The table's "Scoring condition" row and each rollout's ``condition`` in the JSON say
   which was used.

Each Eureka candidate's training run (its policy, ~6 MB for sb3-ppo's default network: the
model and its final checkpoint) goes to ``--out``/eureka/SKILL-policies/; by default
(``--keep-policies best``) only each iteration's best candidate's stays (N per skill, the
scored best among them), ``--keep-policies all`` keeps all K x N. The JSON gives the folder's
size (``policy_folders_mb``).

It reports, per skill and averaged, the paper's table rows for both methods: parallel envs,
PPO iterations (all candidates together, and per trained policy), wall clock, CPU-hours, LLM
tokens (MimicAgent: those its reference's generation used, from the reference's metadata;
Eureka: the search's), env steps trained, F, F success, the selection F and the scoring
rollout's length (steps, seconds, each robot's episode). CPU-hours are the user + system CPU
time of this script and of its child processes once they have exited and been reaped
(``getrusage`` ``RUSAGE_SELF`` + ``RUSAGE_CHILDREN``): the candidates' training processes, every
env's reward-program child and the search's validation sandbox are all closed before the
figure is read. Every figure comes from this run. The JSON goes to ``benchmarks/results/``
after every skill (a crash keeps the skills done) and a plot next to it at the end. The
offline backend (default) serves the hand-written rewards with scripted variations and uses
no tokens; ``--backend anthropic`` uses the LLM (``ANTHROPIC_API_KEY``). Every setting is
checked before anything trains (each skill's reference, fitness function and, offline,
hand-written reward; counts >= 1; the backend and its key): a bad one is one ``error:`` line,
exit status 2. The token row says where a zero comes from (a built-in reference records no
generation; the offline writer is no LLM), and the plot marks a figure that does not exist (no
generation recorded, no fitness) "n/a" rather than drawing it as 0.

    python benchmarks/eureka_vs_mimic.py [--skills Trot,FrontFlip] [--robot go2w]
        [--budget-min 10] [--samples 16] [--iterations 5] [--backend offline] [--randomize]
"""

from __future__ import annotations

import dataclasses
import resource
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from _common import UsageError, parse_args, results_path, save_results
from _eureka_vs_mimic_report import BUILTIN_NOTE, average, save_plot, table

BACKENDS = ("offline", "anthropic")
"""Eureka's reward writers."""
KEEP_POLICIES = ("best", "all")
"""``--keep-policies``: :attr:`reference_gen.eureka.search.SearchConfig.keep_policies`."""

SCORING_SEED_OFFSET = 20_000
"""Both final policies are scored on a rollout reset with ``--seed`` plus this: a seed neither
training nor the search's selection rollout (``--seed`` + 10 000) used."""

CPU_NOTE = (
    "CPU-hours: user + system CPU time of this script and of its child processes once they "
    "exited and were reaped (getrusage RUSAGE_SELF + RUSAGE_CHILDREN: training processes, "
    "reward-program children, the validation sandbox); the machine may be shared."
)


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
    """Eureka's reward writer: offline or anthropic (needs ANTHROPIC_API_KEY)."""
    rollout_robots: int = 4
    """Robots in each final policy's scoring rollout."""
    seed: int = 0
    """Training and rollout seed."""
    randomize: bool = False
    """Score both final policies with domain randomization, observation noise and pushes on
    (mimic eval's randomized condition); off: the nominal env."""
    out: str = ""
    """Folder of the training runs (default: a temporary folder)."""
    keep_policies: str = "best"
    """Eureka candidates' training runs kept: best (each iteration's best) or all (K x N)."""


def cpu_seconds() -> float:
    """User + system CPU time of this process and its reaped children, s (see ``CPU_NOTE``)."""
    total = 0.0
    for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN):
        ru = resource.getrusage(who)
        total += ru.ru_utime + ru.ru_stime
    return total


def folder_mb(path: Path | None) -> float:
    """The size of the files under ``path``, MB (0 when it does not exist)."""
    if path is None or not path.is_dir():
        return 0.0
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file()) / 1e6


# --------------------------------------------------------------------------- checks


def check_counts(args: Args) -> None:
    """Counts and budgets a run needs (raises :class:`UsageError`)."""
    for flag, value in (
        ("--samples", args.samples),
        ("--iterations", args.iterations),
        ("--num-envs", args.num_envs),
        ("--rollout-robots", args.rollout_robots),
        ("--min-candidate-steps", args.min_candidate_steps),
    ):
        if value < 1:
            raise UsageError(f"{flag} must be >= 1, got {value}")
    if args.workers < 0:
        raise UsageError(f"--workers must be >= 0 (0: the usable cores), got {args.workers}")
    if not args.budget_min > 0:
        raise UsageError(f"--budget-min must be > 0 minutes, got {args.budget_min:g}")
    if args.backend not in BACKENDS:
        raise UsageError(f"--backend must be one of {', '.join(BACKENDS)}, got {args.backend!r}")
    if args.keep_policies not in KEEP_POLICIES:
        raise UsageError(
            f"--keep-policies must be one of {', '.join(KEEP_POLICIES)}, got {args.keep_policies!r}"
        )


def check_skill(args: Args, skill: str) -> None:
    """Everything a skill needs before anything trains: its reference (the MimicAgent
    policy's), its task fitness function, both envs and, offline, a hand-written reward."""
    from mimic_envs import references
    from reference_gen.eureka.fitness import fitness_function
    from reference_gen.eureka.human_rewards import human_reward_skills
    from reference_gen.eureka.ppo_trainer import env_exists, eureka_env_id

    try:
        references.load(args.robot, skill)
    except LookupError as exc:
        raise UsageError(str(exc).strip("'\"")) from None
    try:
        fitness_function(args.robot, skill)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    for env_id in (references.env_id(args.robot, skill), eureka_env_id(args.robot, skill)):
        if not env_exists(env_id):
            raise UsageError(f"no env {env_id} in this installation (update MimicAgent)")
    if args.backend == "offline" and skill not in human_reward_skills(args.robot):
        raise UsageError(
            f"the offline backend has no hand-written reward for {skill} on {args.robot}; use "
            "--backend anthropic (with ANTHROPIC_API_KEY set)"
        )


def setup(args: Args) -> tuple[Args, list[str], Any]:
    """The checked arguments, the skills and the reward writer's client, before any training.

    Raises:
        UsageError: a setting the run cannot start with (one line).
    """
    import mimic_envs  # noqa: F401  (registers the ids)
    from mimic_envs.robots import normalize_name
    from reference_gen.agents.llm import MissingAPIKeyError, MissingDependencyError, make_client
    from reference_gen.eureka.offline_writer import OfflineRewardWriter
    from reference_gen.sandbox import IsolationUnavailableError, require_isolation

    check_counts(args)
    try:
        args = dataclasses.replace(args, robot=normalize_name(args.robot))
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    skills = [s.strip() for s in args.skills.split(",") if s.strip()]
    if not skills:
        raise UsageError("--skills names no skill (e.g. --skills Trot,FrontFlip)")
    for skill in skills:
        check_skill(args, skill)
    try:
        require_isolation()  # the Eureka envs run LLM-written reward programs
        client = OfflineRewardWriter() if args.backend == "offline" else make_client("anthropic")
    except (MissingAPIKeyError, MissingDependencyError, IsolationUnavailableError) as exc:
        raise UsageError(str(exc)) from None
    return args, skills, client


# --------------------------------------------------------------------------- the two methods


def run_mimic(args: Args, skill: str, out: Path) -> dict[str, Any]:
    """Train the MimicAgent policy for the budget and score it with F."""
    from mimic_envs import references
    from mimic_envs.trainers import get_trainer, load_policy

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
    run = trainer.train(env_id, cfg, out, seed=args.seed, steps=10**9, progress=False,
                        overwrite=True)  # fmt: skip
    wall, cpu = time.perf_counter() - t0, cpu_seconds() - cpu0
    # the updates that ran: sb3-ppo's env_steps are those of the rollouts it trained on
    iters = run.env_steps // (cfg.num_steps * cfg.num_envs)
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
        **score(args, skill, load_policy(run.policy_dir), mimic_env=env_id),
    }


def score(
    args: Args, skill: str, policy: Any, *, mimic_env: str | None = None, reward: str = ""
) -> dict[str, Any]:
    """F of ``policy`` on the scoring rollout (see the module docstring), with the rollout's
    length: a Mimic env's (``mimic_env``) or the Eureka env's (rewarded by ``reward``)."""
    from reference_gen.eureka.fitness import evaluate_fitness
    from reference_gen.eureka.mimic_rollout import mimic_policy_rollout
    from reference_gen.eureka.policy_rollout import eureka_policy_rollout
    from reference_gen.eureka.ppo_trainer import eureka_env_id

    seed = args.seed + SCORING_SEED_OFFSET
    condition = scoring_condition(args)
    kwargs = condition_kwargs(condition)
    if mimic_env is not None:
        rollout = mimic_policy_rollout(
            policy, mimic_env, robots=args.rollout_robots, seed=seed, **kwargs
        )
    else:
        rollout = eureka_policy_rollout(
            policy, eureka_env_id(args.robot, skill), reward=reward, robot=args.robot,
            skill=skill, robots=args.rollout_robots, seed=seed, **kwargs,
        )  # fmt: skip
    fit = evaluate_fitness(rollout, skill)
    summary = rollout.length_summary() | {"seed": seed, "condition": condition}
    return {"fitness": fit.to_dict(), "rollout": summary}


def scoring_condition(args: Args) -> str:
    """The scoring rollout's condition: ``"randomized"`` with ``--randomize``, else
    ``"nominal"`` (:data:`mimic_envs.evaluation.CONDITIONS`)."""
    return "randomized" if args.randomize else "nominal"


def condition_kwargs(condition: str) -> dict[str, Any]:
    """The env arguments of a scoring ``condition``, the same for the Mimic and the Eureka env:
    ``mimic eval``'s (:func:`~mimic_envs.evaluation.condition_env_kwargs`: randomization and
    observation noise on or off, default pushes when randomized, phase-0 starts), without its
    observation mode (each policy keeps its own)."""
    from mimic_envs.evaluation import condition_env_kwargs

    kwargs = condition_env_kwargs(None, None, condition)
    kwargs.pop("obs_mode")
    return kwargs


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


def run_eureka(args: Args, skill: str, total_steps: int, out: Path, client: Any) -> dict[str, Any]:
    """The Eureka search with ``total_steps`` env steps over all its candidates, then its best
    candidate's policy scored on the fresh rollout."""
    from mimic_envs.envs.physics import usable_cores
    from mimic_envs.trainers import load_policy
    from reference_gen.eureka.ppo_trainer import PPOCandidateTrainer, eureka_env_id
    from reference_gen.eureka.search import SearchConfig, run_search
    from reference_gen.eureka.training import TrainingBudget
    from reference_gen.sandbox import Sandbox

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
        keep_policies=args.keep_policies,
    )
    trainer = PPOCandidateTrainer(
        args.robot, skill, num_envs=args.num_envs, workers=workers,
        rollout_robots=args.rollout_robots, work_dir=out / f"{skill}-policies",
    )  # fmt: skip
    cpu0, t0 = cpu_seconds(), time.perf_counter()
    with Sandbox() as validation:  # closed (its worker reaped) before the CPU time is read
        result = run_search(config, client, trainer, sandbox=validation)
    wall, cpu = time.perf_counter() - t0, cpu_seconds() - cpu0
    trained = [c for it in result.iterations for c in it.candidates if c.training is not None]
    iters = sum(int(c.training.info.get("ppo_iterations") or 0) for c in trained)
    row: dict[str, Any] = {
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
        "fitness": None,
        "selection_fitness": None,
        "rollout": None,
        "best_iterations": [row["best_fitness"] for row in result.table()],
        "run_dir": str(result.run_dir),
        "policy_folders_mb": folder_mb(trainer.work_dir),
    }
    best = result.best
    if best is None or best.fitness is None or best.training is None:
        return row
    policy_dir = best.training.info["policy_dir"]
    assert best.folder is not None and best.source is not None
    row |= {
        "best_candidate": str(best.folder.relative_to(result.run_dir)),
        "best_policy": policy_dir,
        "selection_fitness": best.fitness.to_dict(),
        "selection_rollout": {
            "steps": best.training.final_rollout.num_steps,
            "episode_steps": list(best.training.final_rollout.episode_steps or ()),
        },
        **score(args, skill, load_policy(policy_dir), reward=best.source),
    }
    return row


# --------------------------------------------------------------------------- report


def main() -> int:
    args = parse_args(Args, __doc__)
    try:
        args, skills, client = setup(args)
    except UsageError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out or tempfile.mkdtemp(prefix="eureka_vs_mimic-"))
    print(f"run folders (policies, TensorBoard logs): {out}", flush=True)
    path = results_path("eureka_vs_mimic")
    per_skill: dict[str, Any] = {}
    for skill in skills:
        print(f"[{skill}] MimicAgent: sb3-ppo for {args.budget_min:g} min ...", flush=True)
        mimic = run_mimic(args, skill, out / "mimic" / skill)
        print(
            f"[{skill}] Eureka: {args.samples} x {args.iterations} candidates sharing "
            f"{mimic['env_steps']:,} env steps ...",
            flush=True,
        )
        eureka = run_eureka(args, skill, mimic["env_steps"], out / "eureka", client)
        per_skill[skill] = {"mimic": mimic, "eureka": eureka}
        print(table(eureka, mimic, f"{args.robot} {skill}") + "\n", flush=True)
        done = {"skills": per_skill, "average": None, "complete": False,
                "scoring_condition": scoring_condition(args)}  # fmt: skip
        save_results("eureka_vs_mimic", dataclasses.asdict(args), done, path, announce=False)
    avg = {m: average([per_skill[s][m] for s in skills]) for m in ("eureka", "mimic")}
    title = f"average over {len(skills)} skill(s)"
    print(table(avg["eureka"], avg["mimic"], title, averaged=True))
    condition = scoring_condition(args)
    print(
        f"Task fitness F: each final policy on a fresh {condition} rollout (seed {args.seed} + "
        f"{SCORING_SEED_OFFSET:,}; Eureka: its best candidate's policy); selection F: the "
        "search's best-of-K x N score it was picked by (nominal; biased upward)."
    )
    print(f"{CPU_NOTE} Eureka's reward writer: {args.backend}.")
    results = {"skills": per_skill, "average": avg, "complete": True, "cpu_measure": CPU_NOTE,
               "scoring_condition": condition}  # fmt: skip
    save_results("eureka_vs_mimic", dataclasses.asdict(args), results, path)
    plot = save_plot(path.with_suffix(".png"), skills, per_skill)
    print(f"results: {path}" + (f"\nplot: {plot}" if plot else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
