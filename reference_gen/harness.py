"""The MimicAgent harness: prompt -> plan -> program -> unit tests -> repair loop -> reference.

Paper, "Agentic Motion Synthesis Pipeline" and "Recursive Self Improvement Loop"::

    planner -> coder -> check_program --pass--> save Reference (+ transcript)
                            |  fail
                            v
               diagnosis -> modifier -> check_program ...   (at most max_loops = N = 3)

``mode="direct"`` is the paper's zero-shot baseline (table "Direct Prompting vs MimicAgent
Harness"): one coder call with the prompt only, no planner, no repair. ``config="C5"`` adds
skill-specific tests written by the unit_test_proposer agent right after planning.

Every failure of a program (syntax, forbidden import, time-out, exception, unreachable IK,
failing unit tests) and every malformed reply (no or several ```python blocks) becomes an
attempt with a report that is fed to the diagnosis and modifier agents; nothing a program or
an LLM does crashes the caller. Generated programs only ever run in the sandbox
(:mod:`reference_gen.sandbox`).
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mimic_envs.files import write_json_atomic
from mimic_envs.references import ReferenceExistsError, env_id, save, user_reference_dir
from mimic_envs.references.registry import BUILTIN_DIR
from mimic_envs.robots import RobotSpec
from mimic_envs.robots import load as load_robot
from reference_gen import agents
from reference_gen.check import check_program
from reference_gen.executor import DEFAULT_FRAMES
from reference_gen.llm import (
    OfflineClient,
    OfflinePromptError,
    TokenBudget,
    TokenBudgetExceeded,
    check_backend,
    make_client,
    match_library,
    offline_prompt_error,
    resolve_model,
    response_text,
    response_usage,
)
from reference_gen.report import ProgramError, UnitTestReport
from reference_gen.unit_tests import CONFIGS

if TYPE_CHECKING:
    from mimic_envs.references import Reference

MODES: tuple[str, ...] = ("harness", "direct")
DEFAULT_MAX_LOOPS = 3
"""Repair loops after the first attempt (paper: N = 3)."""
DEFAULT_TOKEN_BUDGET = 400_000
"""Tokens (input + output) one run may use; the paper's harness averages ~17K per skill."""
TRANSCRIPT_VERSION = 1

EventHandler = Callable[[str, dict[str, Any]], None]
"""``on_event(kind, data)``: progress callback; kinds are ``plan``, ``skill_tests``,
``call``, ``attempt``, ``saved`` and ``done``."""


class LLMRequestError(ValueError):
    """The API refused a request for a reason retrying cannot fix (bad key, unknown model)."""


class _LLMCallFailed(RuntimeError):
    """A client call failed after the client's own retries; the run stops with the reason."""


@dataclass
class GenerationResult:
    """Outcome of :func:`generate`.

    ``attempts`` are numbered from 0: attempt 0 is the coder's program, attempt ``i >= 1`` the
    program after the ``i``-th repair loop (diagnosis + modifier).
    """

    prompt: str
    robot: str
    skill: str
    mode: str
    config: str
    model: str
    backend: str
    max_loops: int
    passed: bool = False
    """Some attempt passed every unit test."""
    loops_used: int = 0
    """Repair loops run (0 when the first attempt passed or the run stopped before repairing)."""
    passed_at_loop: int | None = None
    """Index of the first passing attempt (0 = the first program), None if none passed."""
    stop_reason: str = ""
    """Why the run ended: ``"passed"``, or ``"max_loops: ..."`` / ``"direct: ..."`` (no attempt
    passed; names the last failure), ``"token_budget: ..."``, ``"llm_error: ..."``."""
    reference: Reference | None = None
    """The passing reference (or the last executable one when nothing passed)."""
    program: str | None = None
    """The passing program, else the last one written."""
    plan: str | None = None
    reports: list[dict[str, Any]] = field(default_factory=list)
    """The unit-test report (JSON contract) of every attempt."""
    programs: list[str | None] = field(default_factory=list)
    """The program of every attempt (None where the reply had no code block)."""
    skill_tests: str | None = None
    """The C5 skill-test program, when one was proposed and accepted."""
    tokens: dict[str, int] = field(default_factory=dict)
    """``{"input", "output", "total", "calls"}`` summed over every call's ``usage``."""
    seconds: float = 0.0
    transcript: dict[str, Any] = field(default_factory=dict)
    path: Path | None = None
    """The saved reference file (None when not saved)."""
    transcript_path: Path | None = None
    env_id: str | None = None
    """``Mimic<Robot>-<Skill>-v0``, set when the reference was saved to the registry."""

    @property
    def attempts(self) -> int:
        """Programs checked (1 + repair loops, or fewer when stopped early)."""
        return len(self.reports)

    @property
    def passed_by_loop(self) -> list[bool]:
        """Cumulative success after ``i`` loops, for ``i = 0 .. max_loops`` (paper's table)."""
        n = 1 if self.mode == "direct" else self.max_loops + 1
        at = self.passed_at_loop
        return [at is not None and at <= i for i in range(n)]

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready summary (without the transcript and the reference arrays)."""
        return {
            "prompt": self.prompt,
            "robot": self.robot,
            "skill": self.skill,
            "mode": self.mode,
            "config": self.config,
            "model": self.model,
            "backend": self.backend,
            "passed": self.passed,
            "loops_used": self.loops_used,
            "passed_at_loop": self.passed_at_loop,
            "passed_by_loop": self.passed_by_loop,
            "max_loops": self.max_loops,
            "stop_reason": self.stop_reason,
            "tokens": dict(self.tokens),
            "seconds": round(self.seconds, 3),
            "reports": self.reports,
            "path": str(self.path) if self.path else None,
            "transcript_path": str(self.transcript_path) if self.transcript_path else None,
            "env_id": self.env_id,
        }


# --------------------------------------------------------------------------- helpers


def env_id_for(spec: RobotSpec, skill: str) -> str:
    """The Gymnasium id of a reference: ``Mimic<Robot>-<Skill>-v0``."""
    return env_id(spec.name, skill)


def skill_exists(robot: str, skill: str) -> Path | None:
    """The existing reference file of ``robot``/``skill`` (user or built-in), or None."""
    for root in (user_reference_dir(), BUILTIN_DIR):
        path = root / robot / f"{skill}.npz"
        if path.exists():
            return path
    return None


def _free_name(robot: str, base: str, overwrite: bool) -> str:
    if overwrite or skill_exists(robot, base) is None:
        return base
    k = 2
    while skill_exists(robot, f"{base}{k}") is not None:
        k += 1
    return f"{base}{k}"


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


def _failed_report(kind: str, message: str, config: str) -> UnitTestReport:
    return UnitTestReport(
        passed=False, score=0.0, config=config, error=ProgramError(kind=kind, message=message)
    )


_FATAL_STATUS = frozenset({400, 401, 403, 404})


def _is_fatal_api_error(exc: BaseException) -> bool:
    status = getattr(exc, "status_code", None)
    return isinstance(status, int) and status in _FATAL_STATUS


# --------------------------------------------------------------------------- one run


class _Run:
    """State of one generation: the client, the budget, the transcript and the events."""

    def __init__(
        self,
        client: Any,
        model: str,
        budget: TokenBudget,
        transcript: dict[str, Any],
        on_event: EventHandler | None,
    ) -> None:
        self.client = client
        self.model = model
        self.budget = budget
        self.transcript = transcript
        self.on_event = on_event
        self.by_role: dict[str, dict[str, int]] = {}

    def emit(self, kind: str, **data: Any) -> None:
        if self.on_event is not None:
            self.on_event(kind, data)

    def call(self, request: agents.Request, attempt: int | None = None) -> str:
        """Send one request; record it, its reply, usage and time in the transcript.

        Raises:
            TokenBudgetExceeded: the budget was spent before this call.
            LLMRequestError: the API refused the request for good (key, model, request).
            OfflinePromptError: the offline backend does not know the prompt.
            _LLMCallFailed: anything else the client raised (recorded first).
        """
        self.budget.check()
        kwargs = request.create_kwargs(self.model)
        entry: dict[str, Any] = {
            "index": len(self.transcript["calls"]),
            "role": request.role,
            "attempt": attempt,
            "model": self.model,
            "max_tokens": request.max_tokens,
            "system": request.system,
            "messages": kwargs["messages"],
        }
        self.transcript["calls"].append(entry)
        t0 = time.perf_counter()
        try:
            response = self.client.messages.create(**kwargs)
        except Exception as exc:
            entry["seconds"] = round(time.perf_counter() - t0, 3)
            entry["error"] = f"{type(exc).__name__}: {exc}"
            if _is_fatal_api_error(exc):
                raise LLMRequestError(
                    f"the LLM API refused the {request.role} request: {type(exc).__name__}: "
                    f"{exc}; check ANTHROPIC_API_KEY and the model name (--model / MIMIC_MODEL)"
                ) from exc
            if isinstance(exc, OfflinePromptError):
                raise
            raise _LLMCallFailed(f"{type(exc).__name__}: {exc}") from exc
        seconds = time.perf_counter() - t0
        text = response_text(response)
        tin, tout = response_usage(response)
        self.budget.add(tin, tout)
        role = self.by_role.setdefault(request.role, {"input": 0, "output": 0, "calls": 0})
        role["input"] += tin
        role["output"] += tout
        role["calls"] += 1
        entry.update(
            response=text,
            stop_reason=getattr(response, "stop_reason", None),
            usage={"input_tokens": tin, "output_tokens": tout},
            seconds=round(seconds, 3),
            error=None,
        )
        self.emit(
            "call",
            role=request.role,
            seconds=seconds,
            input_tokens=tin,
            output_tokens=tout,
            total_tokens=self.budget.total,
        )
        return text

    def tokens(self) -> dict[str, int]:
        t = self.budget.to_dict()
        return {
            "input": t["input"],
            "output": t["output"],
            "total": t["total"],
            "calls": t["calls"],
        }


def _resolve_client(
    client: Any, backend: str, model: str | None, prompt: str, robot: str
) -> tuple[Any, str, str]:
    """(client, model, backend) for a run; fails fast for prompts offline cannot serve."""
    if client is None:
        check_backend(backend)
        if backend == "offline" and match_library(prompt, robot) is None:
            raise offline_prompt_error(prompt, robot)
        client = make_client(backend, model)
    if isinstance(client, OfflineClient):
        backend = "offline"
        if match_library(prompt, robot) is None:
            raise offline_prompt_error(prompt, robot)
    return client, resolve_model(backend, model), backend


def generate(
    prompt: str,
    robot: str,
    *,
    client: Any = None,
    backend: str = "anthropic",
    model: str | None = None,
    max_loops: int = DEFAULT_MAX_LOOPS,
    mode: str = "harness",
    name: str | None = None,
    save: bool = True,
    config: str = "C4",
    overwrite: bool = False,
    token_budget: int | None = DEFAULT_TOKEN_BUDGET,
    save_failed: bool = False,
    frames: int = DEFAULT_FRAMES,
    on_event: EventHandler | None = None,
) -> GenerationResult:
    """Generate a reference trajectory for a skill prompt with the MimicAgent harness.

    Args:
        prompt: the skill in natural language.
        robot: ``"go2"`` or ``"go2w"``.
        client: an LLM client (``anthropic.Anthropic`` or anything with its
            ``messages.create``); built from ``backend`` when None.
        backend: ``"anthropic"`` (needs ``ANTHROPIC_API_KEY``) or ``"offline"`` (the
            built-in library; only its own skills).
        model: model id (default ``$MIMIC_MODEL`` or :data:`reference_gen.llm.DEFAULT_MODEL`).
        max_loops: repair loops after the first attempt (paper: N = 3).
        mode: ``"harness"`` (planner + repair loop) or ``"direct"`` (one coder call).
        name: CamelCase skill name; derived from the planner's ``NAME:`` line (or the prompt)
            when None, with a numeric suffix if that name is taken.
        save: save a passing reference (and the transcript) to the user registry.
        config: unit-test configuration ``"C0"`` ... ``"C5"``; C5 adds LLM-proposed
            skill-specific tests (harness mode only).
        overwrite: replace an existing reference of the same name.
        token_budget: tokens (input + output) the run may use; None for no limit. When it runs
            out the run stops with ``stop_reason="token_budget: ..."``.
        save_failed: also save the last executable reference when nothing passed (its meta
            records the failing report).
        frames: keyframes per reference (T + 1).
        on_event: progress callback ``on_event(kind, data)`` (see :data:`EventHandler`).

    Returns:
        The :class:`GenerationResult`.

    Raises:
        ValueError: bad arguments (mode, config, loops, name, robot, backend).
        ReferenceExistsError: ``name`` is taken and ``overwrite`` is False (raised before any
            LLM call).
        OfflinePromptError: offline backend and a prompt the built-in library does not know.
        MissingAPIKeyError: anthropic backend without ``ANTHROPIC_API_KEY``.
        LLMRequestError: the API refused a request for good (bad key, unknown model).
    """
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}; choose one of {', '.join(MODES)}")
    if config not in CONFIGS:
        raise ValueError(
            f"unknown unit-test configuration {config!r}; choose one of {', '.join(CONFIGS)}"
        )
    if not isinstance(max_loops, int) or max_loops < 0:
        raise ValueError(f"max_loops must be a non-negative integer, got {max_loops!r}")
    if not isinstance(prompt, str) or not prompt.strip():
        raise ValueError("the skill prompt is empty; describe the skill in a sentence")
    prompt = prompt.strip()
    spec = load_robot(robot)
    if name is not None:
        if not agents.SKILL_NAME.match(name):
            raise ValueError(
                f"skill name {name!r} is not CamelCase (letters and digits, starting upper-case),"
                " e.g. 'FrontFlip'; it becomes the env id Mimic<Robot>-<Skill>-v0"
            )
        existing = skill_exists(spec.name, name) if save and not overwrite else None
        if existing is not None:
            raise ReferenceExistsError(
                f"reference {spec.name}/{name} already exists at {existing}; pass overwrite=True "
                "(CLI: --overwrite) to replace it, or choose another --name"
            )
    client, model, backend = _resolve_client(client, backend, model, prompt, spec.name)

    transcript: dict[str, Any] = {
        "version": TRANSCRIPT_VERSION,
        "prompt": prompt,
        "robot": spec.name,
        "skill": name,
        "mode": mode,
        "config": config,
        "backend": backend,
        "model": model,
        "max_loops": max_loops,
        "token_budget": token_budget,
        "started": _now(),
        "plan": None,
        "skill_tests": None,
        "calls": [],
        "attempts": [],
    }
    run = _Run(client, model, TokenBudget(token_budget), transcript, on_event)
    result = GenerationResult(
        prompt=prompt,
        robot=spec.name,
        skill=name or "",
        mode=mode,
        config=config,
        model=model,
        backend=backend,
        max_loops=max_loops,
    )
    t_start = time.perf_counter()
    try:
        _loop(run, result, spec, name, overwrite, frames)
    except TokenBudgetExceeded as exc:
        result.stop_reason = f"token_budget: {exc}"
    except _LLMCallFailed as exc:  # an API failure that retries did not cure
        result.stop_reason = f"llm_error: {exc}"
    except BaseException:  # refusals (LLMRequestError, OfflinePromptError), interrupts, bugs
        _finish(run, result, t_start)
        with contextlib.suppress(OSError):  # never mask the original error
            _write_transcript(result, spec, save)
        raise
    _finish(run, result, t_start)
    if save:
        _save(result, spec, name is not None, overwrite and name is not None, save_failed)
        _write_transcript(result, spec, save)
        if result.path is not None:
            run.emit("saved", path=result.path, env_id=result.env_id)
    run.emit("done", result=result)
    return result


def _loop(
    run: _Run,
    result: GenerationResult,
    spec: RobotSpec,
    name: str | None,
    overwrite: bool,
    frames: int,
) -> None:
    """Plan, code, check and repair; fills ``result`` as it goes."""
    prompt, config = result.prompt, result.config
    plan_text: str | None = None
    suite = None
    if result.mode == "harness":
        reply = run.call(agents.planner_request(prompt, spec, config=config))
        plan = agents.parse_plan(reply)
        plan_text = plan.text
        result.plan = run.transcript["plan"] = plan_text
        if name is None:
            base = plan.name or agents.name_from_prompt(prompt)
            name = _free_name(spec.name, base, False)  # overwrite applies to explicit names only
        run.emit("plan", name=name, plan=plan_text)
        if config == "C5":
            suite = _propose_skill_tests(run, prompt, spec, plan_text)
            result.skill_tests = suite.source if suite is not None else None
    elif name is None:
        name = _free_name(spec.name, agents.name_from_prompt(prompt), False)
    result.skill = run.transcript["skill"] = name
    extra = suite.extra_tests() if suite is not None else None
    skill_src = suite.source if suite is not None else None
    generator = (
        f"mimicagent harness {run.model}" if result.mode == "harness" else f"direct {run.model}"
    )
    meta = {
        "prompt": prompt,
        "generator": generator,
        "plan": plan_text,
        "model": run.model,
        "backend": result.backend,
        "mode": result.mode,
    }
    if skill_src:
        meta["skill_tests"] = skill_src

    n_attempts = 1 if result.mode == "direct" else 1 + result.max_loops
    request = agents.coder_request(prompt, spec, plan_text, config=config, skill_tests=skill_src)
    program: str | None = None
    for attempt in range(n_attempts):
        t0 = time.perf_counter()
        reply = run.call(request, attempt)
        try:
            program = agents.extract_python(reply)
            report = check_program(
                program,
                spec.name,
                frames=frames,
                config=config,
                skill=name,
                meta={**meta, "attempt": attempt},
                extra_tests=extra,
            )
            candidate: str | None = program
        except agents.ReplyFormatError as exc:
            report = _failed_report(exc.kind, str(exc), config)
            candidate = None
        seconds = time.perf_counter() - t0
        result.reports.append(report.to_dict())
        result.programs.append(candidate)
        if report.reference is not None:  # keep the last executable reference
            result.reference = report.reference
        if candidate is not None:
            result.program = candidate
        run.transcript["attempts"].append(
            {
                "index": attempt,
                "program": candidate,
                "report": report.to_dict(),
                "summary": report.summary(),
                "seconds": round(seconds, 3),
            }
        )
        result.loops_used = attempt
        run.emit(
            "attempt",
            index=attempt,
            passed=report.passed,
            report=report,
            summary=report.summary(),
            tokens=run.tokens(),
        )
        if report.passed:
            result.passed = True
            result.passed_at_loop = attempt
            result.stop_reason = "passed"
            return
        if attempt + 1 >= n_attempts:
            break
        # Repair loop: diagnosis reads everything, the modifier revises the program.
        report_text = agents.format_report(report, frames)
        if candidate is None and program is not None:
            report_text += (
                "\n(The reply had no usable program; the program shown is the last one that "
                "could be extracted, from an earlier attempt.)"
            )
        feedback = run.call(
            agents.diagnosis_request(
                prompt,
                spec,
                plan_text,
                program,
                report_text,
                attempt=attempt + 1,
                max_attempts=n_attempts,
                config=config,
                skill_tests=skill_src,
            ),
            attempt,
        )
        request = agents.modifier_request(
            prompt,
            spec,
            plan_text,
            program,
            report_text,
            feedback,
            next_attempt=attempt + 2,
            max_attempts=n_attempts,
            config=config,
            skill_tests=skill_src,
        )
    last = result.reports[-1]
    why = (last.get("error") or {}).get("kind") or ", ".join(
        k for k, t in last.get("tests", {}).items() if not t.get("passed")
    )
    if result.mode == "direct":
        result.stop_reason = f"direct: the single attempt failed ({why})"
    else:
        result.stop_reason = (
            f"max_loops: no attempt passed after {result.max_loops} repair loop(s); the last "
            f"attempt failed ({why})"
        )


def _propose_skill_tests(run: _Run, prompt: str, spec: RobotSpec, plan: str) -> Any:
    """C5: ask for skill-specific tests; returns a SkillTestSuite or None (recorded why)."""
    from reference_gen.skill_tests import SkillTestSuite

    reply = run.call(agents.unit_test_proposer_request(prompt, spec, plan))
    try:
        suite = SkillTestSuite(agents.extract_python(reply), spec)
    except ValueError as exc:  # ReplyFormatError included: C5 then runs as C4
        run.transcript["skill_tests"] = {"source": None, "error": str(exc)}
        run.emit("skill_tests", names=[], error=str(exc))
        return None
    run.transcript["skill_tests"] = {"source": suite.source, "names": list(suite.names)}
    run.emit("skill_tests", names=list(suite.names), error=None)
    return suite


def _finish(run: _Run, result: GenerationResult, t_start: float) -> None:
    result.seconds = time.perf_counter() - t_start
    result.tokens = run.tokens()
    t = run.transcript
    t.update(
        finished=_now(),
        seconds=round(result.seconds, 3),
        skill=result.skill or t.get("skill"),
        passed=result.passed,
        passed_at_loop=result.passed_at_loop,
        loops_used=result.loops_used,
        stop_reason=result.stop_reason,
        tokens=result.tokens,
        tokens_by_role=run.by_role,
    )
    result.transcript = t


def _save(
    result: GenerationResult, spec: RobotSpec, named: bool, overwrite: bool, save_failed: bool
) -> None:
    ref = result.reference
    if ref is None or not (result.passed or save_failed):
        return
    ref = ref.with_meta(
        skill=result.skill,
        tokens=result.tokens,
        transcript=f"{result.skill}.transcript.json",
        program=result.program if result.passed else ref.meta.get("program"),
    )
    for _ in range(20):
        try:
            result.path = save(ref, skill=result.skill, overwrite=overwrite)
            break
        except ReferenceExistsError:
            if named:  # an explicit name appeared meanwhile: report, never overwrite
                result.stop_reason += " (not saved: the name was taken meanwhile)"
                return
            result.skill = _free_name(spec.name, result.skill, False)
            ref = ref.with_meta(skill=result.skill, transcript=f"{result.skill}.transcript.json")
    else:
        result.stop_reason += " (not saved: no free skill name found)"
        return
    result.reference = ref
    result.env_id = env_id_for(spec, result.skill)
    result.transcript["skill"] = result.skill


def _write_transcript(result: GenerationResult, spec: RobotSpec, save: bool) -> None:
    if not save:
        return
    skill = result.skill or "Unnamed"
    folder = user_reference_dir() / spec.name
    if result.path is not None:
        target = folder / f"{skill}.transcript.json"
    else:
        stamp = _dt.datetime.now(_dt.UTC).strftime("%Y%m%dT%H%M%S")
        target = folder / "failed" / f"{skill}-{stamp}.transcript.json"
    result.transcript["reference_path"] = str(result.path) if result.path else None
    result.transcript["env_id"] = result.env_id
    result.transcript_path = write_json_atomic(target, result.transcript, indent=1)
