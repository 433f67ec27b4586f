"""Eureka's evolutionary reward search (paper, "Baselines": K candidates x N iterations).

Each iteration asks the reward writer for K candidate reward programs (one request per
sample), validates each (:func:`~reference_gen.eureka.reward_runner.validate_reward_program`),
trains a policy on each with the pluggable trainer, scores the final policy's rollout with the
skill's task fitness F (:mod:`reference_gen.eureka.fitness`) and keeps the best. The next
iteration's request carries the best candidate's reply and the reward reflection on it
(fitness, success, every component's values at the training checkpoints with max / mean / min
/ trend). A candidate that fails (no code block, refused by validation, an error during training)
counts as a failed sample, and its slot is sampled again, with the error fed back, up to
``max_retries`` times (in rounds: all K slots are sampled and checked, the valid candidates
trained, ``workers`` at a time, then the failed slots sampled again). As in Eureka, an
iteration in which every candidate failed leaves the conversation as it was. Every sample's
reply, program, training curve, fitness and tokens go into a timestamped run folder
(:class:`~reference_gen.eureka.run_folder.RunFolder`). A trainer that keeps each candidate's
training run (``training.info["run_dir"]``, as
:class:`~reference_gen.eureka.ppo_trainer.PPOCandidateTrainer` with a ``work_dir`` does) keeps
all K x N of them unless ``keep_policies="best"``: then each iteration's best candidate's run
stays and the others are deleted once the iteration is scored.

LLM calls go through :class:`reference_gen.agents.calls.RunState` (transcript, token accounting,
:class:`~reference_gen.agents.llm.TokenBudget`), as every other agent's do. A spent token budget
or an LLM call that failed for good after its retries
(:class:`~reference_gen.agents.calls.LLMCallFailed`, a refusal included) ends the search early:
the iterations finished before it are kept, and so are the candidates of the stopped iteration
settled in its earlier rounds (scored as a normal iteration, its ``summary.json`` written;
samples of the round that stopped are not trained). Their best program is registered and the
summary written, and :attr:`SearchResult.stopped` says why.
"""

from __future__ import annotations

import shutil
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mimic_envs.robots import load as load_spec
from mimic_envs.robots import normalize_name
from reference_gen.agents.calls import EventHandler, LLMCallFailed, RunState
from reference_gen.agents.llm import TokenBudget, TokenBudgetExceeded, resolve_model
from reference_gen.agents.replies import ReplyFormatError
from reference_gen.agents.requests import Request
from reference_gen.eureka import reward_writer
from reference_gen.eureka.fitness import Fitness, evaluate_fitness, fitness_function
from reference_gen.eureka.reward_program import RewardProgramError
from reference_gen.eureka.reward_runner import validate_reward_program
from reference_gen.eureka.run_folder import RunFolder
from reference_gen.eureka.training import CandidateTraining, TrainingBudget

__all__ = ["Candidate", "Iteration", "SearchConfig", "SearchResult", "run_search"]

TrainCandidate = Callable[[str, TrainingBudget], CandidateTraining]
KEEP_POLICIES = ("all", "best")
"""What :attr:`SearchConfig.keep_policies` can be."""


@dataclass(frozen=True)
class SearchConfig:
    """Settings of one search.

    Attributes:
        robot: ``"go2"`` or ``"go2w"``.
        skill: the skill (must have a task fitness function).
        task: the task description given to the reward writer (default: the built-in
            library's prompt for the skill).
        samples: K, candidates per iteration (Eureka: 16).
        iterations: N, evolutionary iterations (Eureka: 5).
        max_retries: extra samples for a candidate slot whose sample failed.
        budget: the training budget of every candidate.
        workers: candidates trained at once (threads calling ``train_candidate``; Eureka
            trains its K candidates in parallel, and
            :class:`~reference_gen.eureka.ppo_trainer.PPOCandidateTrainer` trains each in its
            own process). 1 trains them one after another.
        model: the LLM model (default :func:`reference_gen.agents.llm.resolve_model`).
        token_budget: stop once this many tokens were used (None: no limit).
        out_dir: the folder that receives the run folder.
        register: register the best program at the end
            (:func:`reference_gen.eureka.registered.register_reward`), so that
            ``gym.make("Eureka{Robot}-{Skill}-v0")`` uses it from then on.
        replace: when registering, replace a program registered earlier (without it an
            earlier one is kept and the result says so).
        keep_policies: ``"all"`` keeps every candidate's training run folder (the trainer's
            ``training.info["run_dir"]``, if it reports one); ``"best"`` deletes, after each
            iteration, those of all its candidates but the best (their ``result.json`` then
            gives ``"pruned_run_dir"`` instead of ``run_dir`` / ``policy_dir``).
    """

    robot: str
    skill: str
    task: str | None = None
    samples: int = 16
    iterations: int = 5
    max_retries: int = 1
    budget: TrainingBudget = field(default_factory=lambda: TrainingBudget(env_steps=1_000_000))
    workers: int = 1
    model: str | None = None
    token_budget: int | None = None
    out_dir: Path = Path("runs/eureka")
    register: bool = False
    replace: bool = False
    keep_policies: str = "all"

    def __post_init__(self) -> None:
        object.__setattr__(self, "robot", normalize_name(self.robot))
        if self.keep_policies not in KEEP_POLICIES:
            raise ValueError(
                f"keep_policies must be one of {', '.join(KEEP_POLICIES)}, got "
                f"{self.keep_policies!r}"
            )
        if self.samples < 1 or self.iterations < 1 or self.max_retries < 0 or self.workers < 1:
            raise ValueError(
                f"a search needs samples >= 1, iterations >= 1, max_retries >= 0 and workers "
                f">= 1, got {self.samples}, {self.iterations}, {self.max_retries}, {self.workers}"
            )
        fitness_function(self.robot, self.skill)  # fails early, naming the known skills

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        return {
            "robot": self.robot,
            "skill": self.skill,
            "task": self.task,
            "samples": self.samples,
            "iterations": self.iterations,
            "max_retries": self.max_retries,
            "workers": self.workers,
            "budget": {
                "env_steps": self.budget.env_steps,
                "checkpoints": self.budget.checkpoints,
                "seed": self.budget.seed,
            },
            "model": self.model,
            "token_budget": self.token_budget,
            "register": self.register,
            "replace": self.replace,
            "keep_policies": self.keep_policies,
        }


@dataclass
class Candidate:
    """One reward-writer sample and what became of it."""

    iteration: int
    index: int
    retry: int
    reply: str
    source: str | None = None
    fitness: Fitness | None = None
    training: CandidateTraining | None = None
    error: dict[str, Any] | None = None
    """``{"stage": "reply" | "validation" | "training", "kind", "message", ...}`` on failure."""
    tokens: dict[str, int] = field(default_factory=dict)
    folder: Path | None = None

    @property
    def ok(self) -> bool:
        """Trained and scored."""
        return self.fitness is not None

    def to_dict(self) -> dict[str, Any]:
        """JSON form (the training curve and component statistics included)."""
        out: dict[str, Any] = {
            "iteration": self.iteration,
            "index": self.index,
            "retry": self.retry,
            "ok": self.ok,
            "fitness": None if self.fitness is None else self.fitness.to_dict(),
            "error": self.error,
            "tokens": self.tokens,
        }
        if self.training is not None:
            out["training"] = {
                "env_steps": self.training.env_steps,
                "wall_s": self.training.wall_s,
                "curve": self.training.curve(),
                "components": {k: v.to_dict() for k, v in self.training.component_stats().items()},
                "info": self.training.info,
            }
        return out


@dataclass
class Iteration:
    """One iteration: its samples (retries included) and its best candidate."""

    number: int
    candidates: list[Candidate]
    best: Candidate | None
    tokens: int

    @property
    def failed(self) -> int:
        """Samples that failed (retries included)."""
        return sum(not c.ok for c in self.candidates)

    def to_dict(self) -> dict[str, Any]:
        """JSON summary."""
        best = self.best
        return {
            "iteration": self.number,
            "samples": len(self.candidates),
            "failed": self.failed,
            "best": None if best is None else {"index": best.index, "retry": best.retry},
            "best_fitness": _fitness_value(best),
            "success": bool(best is not None and best.fitness is not None and best.fitness.success),
            "tokens": self.tokens,
        }


@dataclass
class SearchResult:
    """The outcome of a search: every iteration, the best candidate overall, the tokens."""

    config: SearchConfig
    iterations: list[Iteration]
    best: Candidate | None
    tokens: dict[str, int]
    run_dir: Path
    transcript: dict[str, Any]
    stopped: str | None = None
    """Why the search ended early (``token budget ...`` or ``llm_error: ...``), or None."""
    registered: Path | None = None
    """Where the best program was registered (``config.register``), or None."""
    register_note: str | None = None
    """Why it was not registered, when ``config.register`` was set and it was not."""

    def table(self) -> list[dict[str, Any]]:
        """One row per iteration: iteration, best fitness, success, tokens, failed samples."""
        return [it.to_dict() for it in self.iterations]


def _fitness_value(cand: Candidate | None) -> float | None:
    """The candidate's fitness value (None when it has none)."""
    return None if cand is None or cand.fitness is None else cand.fitness.value


def _default_task(robot: str, skill: str) -> str:
    from reference_gen.library import catalogue as library

    try:
        return library.get_record(robot, skill).prompt
    except (KeyError, ValueError, LookupError):
        return f"the robot performs the skill {skill}"


def run_search(
    config: SearchConfig,
    client: Any,
    train_candidate: TrainCandidate,
    *,
    on_event: EventHandler | None = None,
    sandbox: Any = None,
    clock: float | None = None,
) -> SearchResult:
    """Run Eureka's search; see the module docstring.

    Args:
        config: the search settings.
        client: an LLM client (``messages.create``), e.g.
            :func:`reference_gen.agents.llm.make_client`
            or :class:`~reference_gen.eureka.offline_writer.OfflineRewardWriter`.
        train_candidate: ``(program_source, budget) -> CandidateTraining``.
        on_event: progress callback ``(kind, data)``; kinds ``iteration``, ``candidate``,
            ``iteration_done``, ``done`` (and ``call`` from every LLM call).
        sandbox: a :class:`reference_gen.sandbox.Sandbox` for validation (one is made per
            validation when omitted).
        clock: time stamp of the run folder name (tests).

    Returns:
        A :class:`SearchResult`; a spent token budget or an :class:`LLMCallFailed` ends the
        search early (``stopped``), keeping the candidates settled before it.

    Raises:
        LLMRequestError: the API refused the search's first request for good (key, model);
            the transcript is written first and its path set as the error's
            ``transcript_path``.
    """
    spec = load_spec(config.robot)
    task = config.task or _default_task(config.robot, config.skill)
    folder = RunFolder(config.out_dir, config.robot, config.skill, clock=clock)
    folder.write_json("config.json", config.to_dict() | {"task": task})
    transcript: dict[str, Any] = {"calls": []}
    model = config.model or getattr(client, "model", None) or resolve_model("anthropic")
    state = RunState(client, model, TokenBudget(config.token_budget), transcript["calls"], on_event)
    duration, cyclic = _skill_clock(config.robot, config.skill)
    first = reward_writer.first_request(
        spec, config.skill, task, duration_s=duration, cyclic=cyclic
    )
    request = first
    iterations: list[Iteration] = []
    best: Candidate | None = None
    stopped = None
    try:
        for number in range(config.iterations):
            state.emit("iteration", iteration=number, of=config.iterations)
            t0 = state.budget.total
            candidates, stop = _run_iteration(
                config, state, request, folder, number, train_candidate, sandbox
            )
            it_best = None
            if candidates:  # a stop in a retry round keeps the rounds before it
                iteration = _score_iteration(
                    config, folder, number, candidates, state.budget.total - t0
                )
                iterations.append(iteration)
                it_best = iteration.best
                if it_best is not None and (
                    best is None or _fitness_value(it_best) > _fitness_value(best)
                ):
                    best = it_best
                    folder.write_text("best_program.py", best.source or "")
                state.emit("iteration_done", **iteration.to_dict())
            if stop is not None:
                stopped = _stop_reason(stop)
                break
            if it_best is not None:
                assert it_best.training is not None and it_best.fitness is not None
                request = reward_writer.reflection_request(
                    first, it_best.reply, it_best.training, it_best.fitness
                )
    except BaseException as exc:
        exc.transcript_path = folder.path / "transcript.json"  # type: ignore[attr-defined]
        raise
    finally:
        folder.write_json("transcript.json", transcript)
    result = SearchResult(
        config, iterations, best, state.tokens(), folder.path, transcript, stopped
    )
    if config.register:
        result.registered, result.register_note = _register_best(result, model)
    folder.write_json(
        "summary.json",
        {
            "iterations": result.table(),
            "best": None if best is None else best.to_dict(),
            "tokens": result.tokens,
            "tokens_by_role": state.by_role,
            "stopped": stopped,
            "registered": None if result.registered is None else str(result.registered),
            "register_note": result.register_note,
        },
    )
    state.emit("done", tokens=result.tokens["total"], best=_fitness_value(best))
    return result


def _stop_reason(exc: Exception) -> str:
    """:attr:`SearchResult.stopped` for a spent token budget or a failed LLM call."""
    if isinstance(exc, LLMCallFailed):  # after the client's retries: stop as a spent budget does
        return f"llm_error: {exc}"
    return str(exc)


def _score_iteration(
    config: SearchConfig, folder: RunFolder, number: int, candidates: list[Candidate], tokens: int
) -> Iteration:
    """Pick the iteration's best candidate, prune the others' runs (``keep_policies="best"``)
    and write ``iter_NN/summary.json``."""
    scored = [c for c in candidates if c.ok]
    it_best = max(scored, key=_fitness_value) if scored else None
    if config.keep_policies == "best":
        _prune_runs(folder, candidates, it_best)
    iteration = Iteration(number, candidates, it_best, tokens)
    folder.write_json(f"iter_{number:02d}/summary.json", iteration.to_dict())
    return iteration


def _register_best(result: SearchResult, model: str) -> tuple[Path | None, str | None]:
    """Register the search's best program; (path, None) or (None, why not)."""
    from reference_gen.eureka import registered

    config, best = result.config, result.best
    if best is None or best.source is None or best.fitness is None:
        return None, "no candidate was trained and scored: nothing to register"
    existing = registered.registered_reward(config.robot, config.skill)
    if existing is not None and not config.replace:
        return None, (
            f"kept the reward program registered earlier at {existing}; this run's best is "
            f"{result.run_dir / 'best_program.py'} (pass --replace to register it instead)"
        )
    meta = {
        "origin": "eureka search",
        "run_dir": str(result.run_dir),
        "iteration": best.iteration,
        "candidate": best.index,
        "retry": best.retry,
        "fitness": best.fitness.to_dict(),
        "model": model,
        "tokens": result.tokens,
        "budget_env_steps": config.budget.env_steps,
    }
    try:
        path = registered.register_reward(
            config.robot, config.skill, best.source, meta, replace=existing is not None
        )
    except OSError as exc:  # the search's results stay in the run folder either way
        return None, f"could not register the best program: {exc}"
    return Path(path), None


def _skill_clock(robot: str, skill: str) -> tuple[float | None, bool | None]:
    """The skill's pass duration and cyclicity from its reference, when it has one."""
    from mimic_envs import references

    try:
        ref = references.load(robot, skill)
    except (LookupError, ValueError, FileNotFoundError):
        return None, None
    return ref.duration_s, ref.cyclic


def _run_iteration(
    config: SearchConfig,
    state: RunState,
    request: Request,
    folder: RunFolder,
    iteration: int,
    train_candidate: TrainCandidate,
    sandbox: Any,
) -> tuple[list[Candidate], TokenBudgetExceeded | LLMCallFailed | None]:
    """The K slots of one iteration, in rounds: every slot is sampled and checked, the valid
    candidates are trained (``config.workers`` at a time), and the slots that failed are
    sampled again with their error, up to ``max_retries`` more rounds.

    Returns the settled candidates, by slot and retry, and what stopped the search (a spent
    token budget or a failed LLM call while a round was sampled: the replies that round had
    received are still checked and trained, and no further round is sampled), or None."""
    out: list[Candidate] = []
    pending = dict.fromkeys(range(config.samples), request)
    stop: TokenBudgetExceeded | LLMCallFailed | None = None
    for retry in range(config.max_retries + 1):
        if not pending or stop is not None:
            break
        batch = []
        for index, req in pending.items():
            try:
                batch.append(_sample(state, req, folder, iteration, index, retry))
            except (TokenBudgetExceeded, LLMCallFailed) as exc:  # the replies paid for count
                stop = exc
                break

        def finish(cand: Candidate) -> None:
            # saved and reported as soon as it is settled (progress bars see each one)
            _save(folder, cand)
            state.emit("candidate", **{k: v for k, v in cand.to_dict().items() if k != "training"})

        def train(cand: Candidate) -> None:
            _train(config, cand, train_candidate)
            finish(cand)

        ready = []
        for cand in batch:
            if _check(config, cand, sandbox):
                ready.append(cand)
            else:
                finish(cand)
        if config.workers > 1 and len(ready) > 1:
            with ThreadPoolExecutor(max_workers=config.workers) as pool:
                list(pool.map(train, ready))
        else:
            for cand in ready:
                train(cand)
        pending = {}
        for cand in batch:
            out.append(cand)
            if not cand.ok:
                assert cand.error is not None
                pending[cand.index] = reward_writer.error_request(
                    request, cand.reply, cand.error["message"]
                )
    out.sort(key=lambda c: (c.index, c.retry))
    return out, stop


def _sample(
    state: RunState, request: Request, folder: RunFolder, iteration: int, index: int, retry: int
) -> Candidate:
    """One reward-writer call, as a candidate with its tokens."""
    before = state.budget.to_dict()
    reply = state.call(request, attempt=retry)
    after = state.budget.to_dict()
    tokens = {k: int(after[k] or 0) - int(before[k] or 0) for k in ("input", "output", "total")}
    cand = Candidate(iteration, index, retry, reply, tokens=tokens)
    cand.folder = folder.candidate_dir(iteration, index, retry)
    return cand


def _check(config: SearchConfig, cand: Candidate, sandbox: Any) -> bool:
    """Parse and validate a sample; record the first failure. True when it may be trained."""
    try:
        cand.source = reward_writer.parse_reply(cand.reply)
    except ReplyFormatError as exc:
        cand.error = {"stage": "reply", "kind": "reply_format", "message": str(exc)}
        return False
    problems = validate_reward_program(cand.source, config.robot, sandbox=sandbox)
    if problems:
        listing = "; ".join(str(p) for p in problems[:5])
        cand.error = {"stage": "validation", **problems[0].to_dict(), "message": listing}
        return False
    return True


def _train(config: SearchConfig, cand: Candidate, train_candidate: TrainCandidate) -> None:
    """Train and score a valid candidate; a failure ends only this candidate."""
    assert cand.source is not None
    t0 = time.perf_counter()
    try:
        training = train_candidate(cand.source, config.budget)
    except RewardProgramError as exc:
        cand.error = {"stage": "training", **exc.to_dict(), "message": str(exc)}
        return
    except Exception as exc:  # a trainer failure ends this candidate, never the search
        cand.error = {
            "stage": "training",
            "kind": "training",
            "message": f"training failed: {type(exc).__name__}: {exc}",
            "seconds": round(time.perf_counter() - t0, 3),
        }
        return
    cand.training = training
    cand.fitness = evaluate_fitness(training.final_rollout, config.skill)


def _prune_runs(folder: RunFolder, candidates: list[Candidate], keep: Candidate | None) -> None:
    """Delete the training run folder of every candidate but ``keep`` and record it in the
    candidate's ``result.json`` (``"pruned_run_dir"``)."""
    for cand in candidates:
        info = cand.training.info if cand.training is not None else {}
        run_dir = info.get("run_dir")
        if cand is keep or not run_dir:
            continue
        shutil.rmtree(run_dir, ignore_errors=True)
        info.pop("run_dir")
        info.pop("policy_dir", None)
        info["pruned_run_dir"] = run_dir
        _save(folder, cand)


def _save(folder: RunFolder, cand: Candidate) -> None:
    assert cand.folder is not None
    rel = cand.folder.relative_to(folder.path)
    folder.write_text(rel / "reply.md", cand.reply)
    if cand.source is not None:
        folder.write_text(rel / "program.py", cand.source)
    folder.write_json(rel / "result.json", cand.to_dict())
