"""The search's real trainer: PPO on the batched ``Eureka…`` env with the candidate's reward.

:class:`PPOCandidateTrainer` is a :class:`~reference_gen.eureka.training.CandidateTrainer`.
For one candidate it

1. trains a policy with a trainer plug-in (``sb3-ppo`` by default, through the public
   :mod:`mimic_envs.trainers` API) on ``gym.make_vec(Eureka{Robot}-{Skill}-v0, num_envs,
   reward=program)`` for the budget's env steps, the env wrapped in a
   :class:`~reference_gen.eureka.training_recorder.RecordingVecEnv` that records, at the
   budget's checkpoints, the mean episode return and every component's mean per-step value
   (the reward reflection's input);
2. runs the final policy deterministically on a few robots of the same env, one episode each,
   and hands back that rollout (:func:`~reference_gen.eureka.policy_rollout.policy_rollout`),
   which the search scores with the task fitness F.

Each candidate trains in a fresh child process (``spawn``), so the K candidates of an
iteration, which the search hands out ``workers`` at a time, train in parallel on separate
cores: each child gets ``usable_cores // workers`` physics threads and one torch thread.
A reward program that raises or returns NaN during training or the rollout makes the env raise
:class:`~reference_gen.eureka.reward_program.RewardProgramError`; the child reports it and this
trainer raises it again in the search's process, where it ends that candidate only. Any other
failure (the child died, the trainer raised) is raised as a ``RuntimeError`` naming it.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import shutil
import sys
import tempfile
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from mimic_envs.trainers.script_guard import refuse_reimported, unguarded_main_line
from reference_gen.eureka.reward_program import RewardProgramError
from reference_gen.eureka.training import CandidateTraining, TrainingBudget

__all__ = ["SELECTION_SEED_OFFSET", "PPOCandidateTrainer", "env_exists", "eureka_env_id"]

SELECTION_SEED_OFFSET = 10_000
"""The final policy's rollout, which the search scores with F, is reset with the budget's
seed plus this (a seed training never used)."""


def eureka_env_id(robot: str, skill: str) -> str:
    """``Eureka{Robot}-{Skill}-v0`` for a registry robot name (``go2w`` -> ``Go2W``)."""
    from mimic_envs.robots import load

    return f"Eureka{load(robot).env_name}-{skill}-v0"


def env_exists(env_id: str) -> bool:
    """Whether ``gym.make_vec(env_id)`` finds the id (``module:Id`` imports the module)."""
    import importlib

    import gymnasium as gym

    import mimic_envs  # noqa: F401  (registers the ids)

    module, _, name = env_id.rpartition(":")
    if module:
        try:
            importlib.import_module(module)
        except ImportError:
            return False
    try:
        gym.spec(name)
    except gym.error.Error:
        return False
    return True


@dataclass
class PPOCandidateTrainer:
    """Trains each reward candidate with PPO; see the module docstring.

    Attributes:
        robot: registry robot name.
        skill: the skill.
        trainer: the trainer plug-in (``mimic_envs.trainers.get_trainer`` name).
        num_envs: robots simulated together while training (Eureka's "parallel envs").
        workers: candidates training at once (the search's ``workers``); sets each child's
            physics threads to ``usable_cores // workers``.
        overrides: trainer config overrides (``make_config``), e.g. ``{"num_steps": 64}``.
        rollout_robots: robots in the final policy's rollout (one episode each).
        work_dir: where each candidate's trainer run folder goes (``train_000/`` ...), its
            policy included (``training.info["policy_dir"]``, to roll it out again); a
            temporary folder, deleted afterwards, when None.
        env_id: the env to train on (default ``Eureka{Robot}-{Skill}-v0``).
        in_process: train in this process instead of a child (debugging; no parallelism).
        unsafe_no_isolation: run the reward program even where the sandbox has no seccomp
            layer (the envs' ``unsafe_no_isolation``; not recommended).
    """

    robot: str
    skill: str
    trainer: str = "sb3-ppo"
    num_envs: int = 16
    workers: int = 1
    overrides: dict[str, Any] = field(default_factory=dict)
    rollout_robots: int = 4
    work_dir: Path | None = None
    env_id: str | None = None
    in_process: bool = False
    unsafe_no_isolation: bool = False
    _counter: Any = field(default_factory=itertools.count, init=False, repr=False)
    _lock: Any = field(default_factory=threading.Lock, init=False, repr=False)

    def __post_init__(self) -> None:
        if self.num_envs < 1 or self.workers < 1 or self.rollout_robots < 1:
            raise ValueError(
                f"num_envs, workers and rollout_robots must be >= 1, got {self.num_envs}, "
                f"{self.workers}, {self.rollout_robots}"
            )
        _refuse_reimported_search()
        if self.env_id is None:
            self.env_id = eureka_env_id(self.robot, self.skill)
        line = None if self.in_process else unguarded_main_line()
        if line is not None:
            raise RuntimeError(
                f"{sys.modules['__main__'].__file__}, line {line}: each candidate trains in a "
                "spawned process, which runs this script's top level again; put the script's "
                'code under `if __name__ == "__main__":` (or pass in_process=True)'
            )

    def physics_threads(self) -> int:
        """Physics threads of each candidate's env: the usable cores shared by the workers."""
        from mimic_envs.envs.physics import usable_cores

        return max(1, usable_cores() // self.workers)

    def __call__(self, program_source: str, budget: TrainingBudget) -> CandidateTraining:
        """Train one candidate; see the module docstring."""
        with self._lock:
            number = next(self._counter)
        temp = None
        if self.work_dir is None:
            temp = tempfile.mkdtemp(prefix="eureka-train-")
            out = Path(temp)
        else:
            out = Path(self.work_dir) / f"train_{number:03d}"
        job = _Job(
            env_id=str(self.env_id),
            robot=self.robot,
            skill=self.skill,
            source=program_source,
            budget=dataclasses.asdict(budget),
            trainer=self.trainer,
            num_envs=self.num_envs,
            num_threads=self.physics_threads(),
            overrides=dict(self.overrides),
            rollout_robots=self.rollout_robots,
            out_dir=str(out),
            unsafe_no_isolation=self.unsafe_no_isolation,
        )
        try:
            outcome = _run_job(job) if self.in_process else _run_in_child(job)
        finally:
            if temp is not None:
                shutil.rmtree(temp, ignore_errors=True)
        kind = outcome["status"]
        if kind == "reward_error":
            raise RewardProgramError(**outcome["error"])
        if kind == "error":
            raise RuntimeError(outcome["message"])
        training: CandidateTraining = outcome["training"]
        if temp is None:
            training.info["run_dir"] = str(out)
        else:  # deleted with the temporary folder
            training.info.pop("policy_dir", None)
        return training


def _refuse_reimported_search() -> None:
    """In a candidate's spawned process, while it imports the parent's script again: the
    script's top level reached a trainer (its guard, if any, does not hold there)."""
    refuse_reimported("a candidate's spawned process")


def _run_in_child(job: _Job) -> dict[str, Any]:
    """:func:`_run_job` in a fresh ``spawn`` process."""
    try:
        with ProcessPoolExecutor(1, mp_context=get_context("spawn")) as pool:
            return pool.submit(_run_job, job).result()
    except BrokenProcessPool as exc:
        raise RuntimeError(
            f"the candidate's training process died ({exc}); a spawned process first imports "
            "the calling script again: if the error printed above comes from that script's "
            'top level, put its code under `if __name__ == "__main__":`'
        ) from None


@dataclass(frozen=True)
class _Job:
    """What a child needs to train one candidate (picklable)."""

    env_id: str
    robot: str
    skill: str
    source: str
    budget: dict[str, Any]
    trainer: str
    num_envs: int
    num_threads: int
    overrides: dict[str, Any]
    rollout_robots: int
    out_dir: str
    unsafe_no_isolation: bool = False


def _run_job(job: _Job) -> dict[str, Any]:
    """Train, record and roll out one candidate (in the child); never raises."""
    try:
        return {"status": "ok", "training": _train(job)}
    except RewardProgramError as exc:
        return {"status": "reward_error", "error": exc.to_dict()}
    except Exception as exc:
        return {"status": "error", "message": f"{type(exc).__name__}: {exc}"}


def _train(job: _Job) -> CandidateTraining:
    from mimic_envs import trainers
    from reference_gen.eureka import training_recorder
    from reference_gen.eureka.policy_rollout import eureka_policy_rollout

    budget = TrainingBudget(**job.budget)
    out = Path(job.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    record = out / "checkpoints.json"
    plugin = trainers.get_trainer(job.trainer)
    recorded_id = f"{training_recorder.__name__}:{training_recorder.RECORDED_ID}"
    cfg = plugin.make_config(recorded_id)
    wanted = {
        "num_envs": job.num_envs,
        "num_threads": job.num_threads,
        "vec_env": "batched",
        "checkpoint_every": 0,
        "torch_threads": 1,
    }
    known = {f.name for f in dataclasses.fields(cfg)}
    if "num_envs" not in known:  # the budget is split over num_envs robots: never drop it
        raise ValueError(
            f"trainer {job.trainer!r} has no num_envs field; Eureka candidates need a PPO "
            "trainer on the batched env (sb3-ppo or torchrl-ppo)"
        )
    cfg = plugin.make_config(
        recorded_id, {k: v for k, v in wanted.items() if k in known} | job.overrides
    )
    cfg = _minibatch_within_rollout(cfg, job.overrides)
    env_kwargs = {
        "eureka_id": job.env_id,
        "record_path": str(record),
        "checkpoints": budget.checkpoint_steps(),
        "reward": job.source,
    }
    unsafe = {"unsafe_no_isolation": True} if job.unsafe_no_isolation else {}
    env_kwargs |= unsafe
    t0 = time.perf_counter()
    result = plugin.train(
        recorded_id,
        cfg,
        out,
        seed=budget.seed,
        steps=budget.env_steps,
        env_kwargs=env_kwargs,
        progress=False,
    )
    train_s = time.perf_counter() - t0
    records = training_recorder.read_records(record)
    if not records:
        raise RuntimeError(f"training recorded no checkpoint (see {out})")
    policy = plugin.load_policy(result.policy_dir)
    rollout = eureka_policy_rollout(
        policy,
        job.env_id,
        reward=job.source,
        robot=job.robot,
        skill=job.skill,
        robots=job.rollout_robots,
        seed=budget.seed + SELECTION_SEED_OFFSET,
        **unsafe,
    )
    names = [k for k in records[0].components if all(k in r.components for r in records)]
    return CandidateTraining(
        checkpoints=tuple(r.env_steps for r in records),
        episode_return=tuple(_finite(r.episode_return) for r in records),
        components={k: tuple(_finite(r.components[k]) for r in records) for k in names},
        final_rollout=rollout,
        env_steps=int(result.env_steps),
        wall_s=train_s,
        info={
            "trainer": job.trainer,
            "num_envs": cfg.num_envs,  # what the trainer really ran (not just what was asked)
            "physics_threads": job.num_threads,
            "ppo_iterations": _ppo_iterations(
                cfg, job.num_envs, budget.env_steps, result.env_steps
            ),
            "episode_length": [r.episode_length for r in records],
            "episodes": [r.episodes for r in records],
            "rollout_steps": rollout.num_steps,
            "rollout_robots": rollout.num_robots,
            "rollout_episode_steps": list(rollout.episode_steps or ()),
            "policy_dir": str(result.policy_dir),
        },
    )


def _minibatch_within_rollout(cfg: Any, overrides: dict[str, Any]) -> Any:
    """``cfg`` with a default ``minibatch_size`` above one rollout (``num_envs * num_steps``,
    e.g. sb3-ppo's 512 with ``num_envs=4``) cut to the rollout, silently: the trainer would
    say so in every candidate's process. An explicit ``minibatch_size`` override is left to the
    trainer, which cuts it to the rollout with its note."""
    names = {f.name for f in dataclasses.fields(cfg)}
    if "minibatch_size" in overrides or not {"num_steps", "minibatch_size"} <= names:
        return cfg
    rollout = cfg.num_envs * cfg.num_steps
    return dataclasses.replace(cfg, minibatch_size=min(cfg.minibatch_size, rollout))


def _finite(x: float) -> float:
    return float(x) if math.isfinite(x) else 0.0


def _ppo_iterations(cfg: Any, num_envs: int, budget_steps: int, trained: int) -> int | None:
    """PPO iterations (rollout + update rounds) of the run, for a config with ``num_steps``
    (the ``sb3-ppo`` rule: ``min(num_steps, max(8, budget // num_envs))`` steps per robot)."""
    num_steps = getattr(cfg, "num_steps", None)
    if not num_steps:
        return None
    per = min(int(num_steps), max(8, budget_steps // num_envs)) * num_envs
    return int(trained) // per  # whole rollouts trained on (sb3-ppo counts no partial one)
