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

Whether a skill is aerial is decided by the plan (or the proposer's flag), not by the
program's ``AERIAL`` (:mod:`reference_gen.aerial`); a disagreement is reported to the
diagnosis agent. A modifier that changes the motion returns a revised plan, which the later
loops, the transcript and the saved reference then record: the plan of a run is always the
plan that its final program follows.

This module is the loop; the run's LLM calls and their recording are in
:mod:`reference_gen.agents.calls`, the :class:`GenerationResult`, the transcript and saving in
:mod:`reference_gen.generation_result` (their public names are re-exported here).
"""

from __future__ import annotations

import contextlib
import time
from typing import Any

from mimic_envs.references import ReferenceExistsError
from mimic_envs.robots import RobotSpec
from mimic_envs.robots import load as load_robot
from reference_gen.aerial import aerial_note, decide_aerial
from reference_gen.agents import requests as agents
from reference_gen.agents.calls import EventHandler, LLMCallFailed, LLMRequestError, RunState
from reference_gen.agents.llm import (
    OfflineClient,
    TokenBudget,
    TokenBudgetExceeded,
    check_backend,
    make_client,
    match_library,
    offline_prompt_error,
    resolve_model,
)
from reference_gen.generation_result import (
    TRANSCRIPT_VERSION,
    GenerationResult,
    PlanHistory,
    env_id_for,
    finish_result,
    free_skill_name,
    new_transcript,
    save_result,
    skill_exists,
    write_transcript,
)
from reference_gen.sandbox import require_isolation
from reference_gen.validation.check import check_program
from reference_gen.validation.executor import DEFAULT_FRAMES
from reference_gen.validation.report import ProgramError, UnitTestReport
from reference_gen.validation.unit_tests import CONFIGS

__all__ = [
    "DEFAULT_MAX_LOOPS",
    "DEFAULT_TOKEN_BUDGET",
    "MODES",
    "TRANSCRIPT_VERSION",
    "EventHandler",
    "GenerationResult",
    "LLMRequestError",
    "env_id_for",
    "generate",
    "skill_exists",
]

MODES: tuple[str, ...] = ("harness", "direct")
DEFAULT_MAX_LOOPS = 3
"""Repair loops after the first attempt (paper: N = 3)."""
DEFAULT_TOKEN_BUDGET = 400_000
"""Tokens (input + output) one run may use; the paper's harness averages ~17K per skill."""


# --------------------------------------------------------------------------- helpers


def _failed_report(kind: str, message: str, config: str) -> UnitTestReport:
    return UnitTestReport(
        passed=False, score=0.0, config=config, error=ProgramError(kind=kind, message=message)
    )


CUSTOM_BACKEND = "custom"
"""The backend recorded for a client the caller passed in (unless the caller names one)."""


def _resolve_client(
    client: Any, backend: str | None, model: str | None, prompt: str, robot: str
) -> tuple[Any, str, str]:
    """(client, model, backend) for a run; fails fast for prompts offline cannot serve.

    Without a client, ``backend`` (default ``"anthropic"``) builds one. A client passed in is
    recorded as ``backend`` when the caller names one, else as ``"custom"``; an
    :class:`OfflineClient` is always ``"offline"``.
    """
    if client is None:
        backend = check_backend(backend or "anthropic")
        if backend == "offline" and match_library(prompt, robot) is None:
            raise offline_prompt_error(prompt, robot)
        client = make_client(backend, model)
    elif backend is None:
        backend = CUSTOM_BACKEND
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
    backend: str | None = None,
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
    aerial: bool | None = None,
    on_event: EventHandler | None = None,
    unsafe_no_isolation: bool = False,
) -> GenerationResult:
    """Generate a reference trajectory for a skill prompt with the MimicAgent harness.

    Args:
        prompt: the skill in natural language.
        robot: ``"go2"`` or ``"go2w"``.
        client: an LLM client (``anthropic.Anthropic`` or anything with its
            ``messages.create``); built from ``backend`` when None.
        backend: the client to build when ``client`` is None: ``"anthropic"`` (the default;
            needs ``ANTHROPIC_API_KEY``) or ``"offline"`` (the built-in library; only its own
            skills). With a ``client``, the name recorded for it (default ``"custom"``).
        model: model id (default ``$MIMIC_MODEL`` or
            :data:`reference_gen.agents.llm.DEFAULT_MODEL`).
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
        aerial: the skill proposer's flag (True: the skill has flight phases). The plan's
            own ``AERIAL:`` line or contact phases take precedence; without a plan or flag the
            program's ``AERIAL`` counts. A program that disagrees is overridden and told why.
        on_event: progress callback ``on_event(kind, data)`` (see :data:`EventHandler`).
        unsafe_no_isolation: run LLM-written code even where the sandbox's seccomp layer is
            unavailable (process-wide; not recommended).

    Returns:
        The :class:`GenerationResult`.

    Raises:
        ValueError: bad arguments (mode, config, loops, name, robot, backend).
        ReferenceExistsError: ``name`` is taken and ``overwrite`` is False (raised before any
            LLM call).
        OfflinePromptError: offline backend and a prompt the built-in library does not know.
        MissingAPIKeyError: anthropic backend without ``ANTHROPIC_API_KEY``.
        LLMRequestError: the API refused a request for good (bad key, unknown model).
        IsolationUnavailableError: no seccomp here and not ``unsafe_no_isolation`` (raised
            before any LLM call).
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
    require_isolation(unsafe_no_isolation)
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

    transcript = new_transcript(
        prompt=prompt,
        robot=spec.name,
        skill=name,
        mode=mode,
        config=config,
        backend=backend,
        model=model,
        max_loops=max_loops,
        token_budget=token_budget,
    )
    run = RunState(client, model, TokenBudget(token_budget), transcript, on_event)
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
        _loop(run, result, spec, name, frames, aerial)
    except TokenBudgetExceeded as exc:
        result.stop_reason = f"token_budget: {exc}"
    except LLMCallFailed as exc:  # an API failure that retries did not cure
        result.stop_reason = f"llm_error: {exc}"
    except BaseException:  # refusals (LLMRequestError, OfflinePromptError), interrupts, bugs
        _finish(run, result, t_start)
        with contextlib.suppress(OSError):  # never mask the original error
            write_transcript(result, spec, save)
        raise
    _finish(run, result, t_start)
    if save:
        save_result(result, spec, name is not None, overwrite and name is not None, save_failed)
        write_transcript(result, spec, save)
        if result.path is not None:
            run.emit("saved", path=result.path, env_id=result.env_id)
    run.emit("done", result=result)
    return result


def _loop(
    run: RunState,
    result: GenerationResult,
    spec: RobotSpec,
    name: str | None,
    frames: int,
    proposer_aerial: bool | None,
) -> None:
    """Plan, code, check and repair; fills ``result`` as it goes."""
    prompt, config = result.prompt, result.config
    plans = PlanHistory(run.transcript, result)
    suite = None
    if result.mode == "harness":
        reply = run.call(
            agents.planner_request(prompt, spec, config=config, aerial=proposer_aerial)
        )
        plan = agents.parse_plan(reply)
        plans.add(plan, "planner", None)
        if name is None:
            # overwrite applies to explicit names only
            name = free_skill_name(spec.name, plan.name or agents.name_from_prompt(prompt), False)
        _set_skill(run, result, name)
        run.emit("plan", name=name, plan=plan.text)
        if config == "C5":
            suite = _propose_skill_tests(run, prompt, spec, plan.text)
            result.skill_tests = suite.source if suite is not None else None
    else:  # direct mode: the coder's NAME line names the skill (provisionally the prompt's words)
        _set_skill(run, result, name or agents.name_from_prompt(prompt))
    extra = suite.extra_tests() if suite is not None else None
    skill_src = suite.source if suite is not None else None
    generator = (
        f"mimicagent harness {run.model}" if result.mode == "harness" else f"direct {run.model}"
    )
    meta = {
        "prompt": prompt,
        "generator": generator,
        "model": run.model,
        "backend": result.backend,
        "mode": result.mode,
    }
    if skill_src:
        meta["skill_tests"] = skill_src
    air_time_active = "feet_air_time" in CONFIGS[config]

    n_attempts = 1 if result.mode == "direct" else 1 + result.max_loops
    request = agents.coder_request(prompt, spec, plans.text, config=config, skill_tests=skill_src)
    program: str | None = None
    for attempt in range(n_attempts):
        t0 = time.perf_counter()
        reply = run.call(request, attempt)
        stop = run.last_stop_reason
        if attempt > 0:  # a modifier reply: it may revise the plan along with the program
            revised, reply = agents.split_revised_plan(reply)
            if revised is not None:
                plans.add(agents.parse_plan(revised), "modifier", attempt)
                run.emit("plan_revised", index=attempt, plan=plans.text)
        if name is None:  # direct mode: the coder's NAME line, else the prompt's words
            base = agents.reply_name(reply) or agents.name_from_prompt(prompt)
            name = free_skill_name(spec.name, base, False)
            _set_skill(run, result, name)
        decision = decide_aerial(plans.aerial, proposer_aerial, None)
        unclosed: str | None = None
        try:
            program = agents.extract_python(reply, stop)
            decision = decide_aerial(plans.aerial, proposer_aerial, program)
            report = check_program(
                program,
                spec.name,
                frames=frames,
                aerial=decision.value,
                config=config,
                skill=name,
                meta={
                    **meta,
                    "plan": plans.text,
                    "aerial_source": decision.source,
                    "attempt": attempt,
                },
                extra_tests=extra,
            )
            candidate: str | None = program
        except agents.UnclosedBlockError as exc:
            report = _failed_report(exc.kind, str(exc), config)
            candidate = None
            unclosed = exc.body or None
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
            plans.follow()  # the run's plan is the plan its final program follows
        entry: dict[str, Any] = {
            "index": attempt,
            "program": candidate,
            "plan_version": plans.version,
            "aerial": decision.to_dict(),
            "stop_reason": stop,
            "report": report.to_dict(),
            "summary": report.summary(),
            "seconds": round(seconds, 3),
        }
        if unclosed is not None:
            entry["unclosed_program"] = unclosed
        run.transcript["attempts"].append(entry)
        result.loops_used = attempt
        note = aerial_note(decision, air_time_active)
        run.emit(
            "attempt",
            index=attempt,
            passed=report.passed,
            report=report,
            summary=report.summary(),
            tokens=run.tokens(),
            aerial_note=note,
        )
        if report.passed:
            result.passed = True
            result.passed_at_loop = attempt
            result.stop_reason = "passed"
            return
        if attempt + 1 >= n_attempts:
            break
        # Repair loop: diagnosis reads everything, the modifier revises the program.
        report_text = agents.feedback_report(
            report, frames, note, candidate, program, unclosed, stop
        )
        if unclosed is not None:
            program = unclosed
        feedback = run.call(
            agents.diagnosis_request(
                prompt,
                spec,
                plans.text,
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
            plans.text,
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


def _set_skill(run: RunState, result: GenerationResult, name: str) -> None:
    result.skill = run.transcript["skill"] = name


def _propose_skill_tests(run: RunState, prompt: str, spec: RobotSpec, plan: str) -> Any:
    """C5: ask for skill-specific tests; returns a SkillTestSuite or None (recorded why)."""
    from reference_gen.validation.skill_tests import SkillTestSuite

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


def _finish(run: RunState, result: GenerationResult, t_start: float) -> None:
    finish_result(result, run.transcript, run.tokens(), run.by_role, t_start)
