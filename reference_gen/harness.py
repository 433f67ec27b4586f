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
an open cycle or a jump between frames, failing unit tests) and every malformed reply (no or
several ```python blocks) becomes an attempt with a report that is fed to the diagnosis and
modifier agents; nothing a program or an LLM does crashes the caller. Generated programs
only ever run in the sandbox (:mod:`reference_gen.sandbox`).

Whether a skill is aerial is decided by the plan (or the proposer's flag), not by the
program's ``AERIAL`` (:mod:`reference_gen.aerial`); a disagreement is reported to the
diagnosis agent. A modifier that changes the motion returns a revised plan, which the later
loops, the transcript and the saved reference then record: the plan of a run is always the
plan that its final program follows.

A run is one record in, one record out: a :class:`GenerationRequest` (what to make, with its
:class:`GenerationOptions`; :mod:`reference_gen.generation_request`) goes to
:func:`run_generation`, which returns the :class:`GenerationResult`
(:mod:`reference_gen.generation_result`): every call, every :class:`Attempt`, every plan
version. The transcript saved beside the reference is written from it
(:meth:`GenerationResult.to_transcript`). :func:`generate` is the keyword front door that
builds the request. This module is the loop; sending and recording the LLM calls is
:mod:`reference_gen.agents.calls` (the public names of these modules are re-exported here).
"""

from __future__ import annotations

import contextlib
import time
from typing import Any

from mimic_envs.references.registry import transcript_file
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
from reference_gen.generation_request import (
    DEFAULT_MAX_LOOPS,
    DEFAULT_TOKEN_BUDGET,
    MODES,
    GenerationOptions,
    GenerationRequest,
)
from reference_gen.generation_result import (
    TRANSCRIPT_VERSION,
    Attempt,
    GenerationResult,
    PlanHistory,
    RunNotSavedError,
    env_id_for,
    free_skill_name,
    keep_unsaved,
    now_iso,
    save_result,
    taken_name_error,
    unwritable_folder_error,
    write_transcript,
)
from reference_gen.sandbox import require_isolation
from reference_gen.validation.check import check_program
from reference_gen.validation.executor import MIN_FRAMES
from reference_gen.validation.report import ProgramError, UnitTestReport
from reference_gen.validation.unit_tests import CONFIGS

__all__ = [
    "DEFAULT_MAX_LOOPS",
    "DEFAULT_TOKEN_BUDGET",
    "MODES",
    "TRANSCRIPT_VERSION",
    "Attempt",
    "EventHandler",
    "GenerationOptions",
    "GenerationRequest",
    "GenerationResult",
    "LLMRequestError",
    "RunNotSavedError",
    "env_id_for",
    "generate",
    "run_generation",
]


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
    frames: int | None = None,
    aerial: bool | None = None,
    on_event: EventHandler | None = None,
    unsafe_no_isolation: bool = False,
) -> GenerationResult:
    """Generate a reference trajectory for a skill prompt with the MimicAgent harness.

    The front door of :func:`run_generation`: it builds the :class:`GenerationRequest`
    (``prompt``, ``robot``, ``name``, ``aerial``) and its :class:`GenerationOptions` (every
    other keyword but ``client`` and ``on_event``) and runs it. The keywords are documented on
    those two classes.

    Args:
        prompt: the skill in natural language.
        robot: ``"go2"`` or ``"go2w"``.
        client: an LLM client (``anthropic.Anthropic`` or anything with its
            ``messages.create``); built from ``backend`` when None.
        on_event: progress callback ``on_event(kind, data)`` (see :data:`EventHandler`).

    Returns:
        The :class:`GenerationResult`.

    Raises:
        The errors of :func:`run_generation`, and ``ValueError`` for a bad argument.
    """
    options = GenerationOptions(
        backend=backend,
        model=model,
        mode=mode,
        config=config,
        max_loops=max_loops,
        token_budget=token_budget,
        save=save,
        overwrite=overwrite,
        save_failed=save_failed,
        frames=frames,
        unsafe_no_isolation=unsafe_no_isolation,
    )
    request = GenerationRequest(prompt, robot, name=name, aerial=aerial, options=options)
    return run_generation(request, client=client, on_event=on_event)


def run_generation(
    request: GenerationRequest, *, client: Any = None, on_event: EventHandler | None = None
) -> GenerationResult:
    """Run one generation: plan, write, check and repair a trajectory program, save the
    reference that passes, and write the transcript from the returned record.

    Args:
        request: what to generate and how (:class:`GenerationRequest`).
        client: an LLM client (``anthropic.Anthropic`` or anything with its
            ``messages.create``); built from ``request.options.backend`` when None.
        on_event: progress callback ``on_event(kind, data)`` (see :data:`EventHandler`).

    Returns:
        The :class:`GenerationResult`; its transcript is :meth:`GenerationResult.to_transcript`.

    Raises:
        ReferenceExistsError: ``request.name`` is taken and ``overwrite`` is False (raised
            before any LLM call).
        OfflinePromptError: offline backend and a prompt the built-in library does not know.
        MissingAPIKeyError: anthropic backend without ``ANTHROPIC_API_KEY``.
        LLMRequestError: the API refused a request for good (bad key, unknown model).
        IsolationUnavailableError: no seccomp here and not ``unsafe_no_isolation`` (raised
            before any LLM call).
        ValueError: an unknown backend, or a ``request.name`` that is reserved (raised before
            any LLM call).
        OSError: the run saves and the user registry's folder cannot be written (raised
            before any LLM call; ``NotADirectoryError``, ``PermissionError``, ...).
        RunNotSavedError: the save failed at the end; the run's reference, program and
            transcript are kept in the error's ``folder`` (its ``result`` is the record).
    """
    options = request.options
    require_isolation(options.unsafe_no_isolation)
    spec = load_robot(request.robot)
    name = request.name
    if name is not None and options.save:
        taken = taken_name_error(spec.name, name, "overwrite=True (CLI: --overwrite)")
        if taken is not None and not options.overwrite:
            raise taken
    if options.save:
        unwritable = unwritable_folder_error(spec.name, "save=False (CLI: --no-save)")
        if unwritable is not None:
            raise unwritable
    client, model, backend = _resolve_client(
        client, options.backend, options.model, request.prompt, spec.name
    )
    result = GenerationResult(
        request=request, model=model, backend=backend, skill=name or "", started=now_iso()
    )
    run = RunState(client, model, TokenBudget(options.token_budget), result.calls, on_event)
    run.emit("started", model=model, backend=backend)  # the client exists (a key was found)
    t_start = time.perf_counter()
    try:
        _loop(run, result, spec)
    except TokenBudgetExceeded as exc:
        result.stop_reason = f"token_budget: {exc}"
    except LLMCallFailed as exc:  # an API failure that retries did not cure
        result.stop_reason = f"llm_error: {exc}"
    except BaseException as exc:  # refusals (LLMRequestError, OfflinePromptError), interrupts
        _finish(run, result, t_start)
        with contextlib.suppress(OSError):  # never mask the original error
            try:
                write_transcript(result)
            except OSError:
                if options.save:
                    keep_unsaved(result)
            with contextlib.suppress(AttributeError):  # the CLI's error line names it
                exc.transcript_path = result.transcript_path
        raise
    _finish(run, result, t_start)
    if options.save:
        try:
            save_result(result, spec)
            write_transcript(result)
        except OSError as exc:  # the folder broke during the run: keep the work elsewhere
            raise _not_saved(result, exc) from exc
        if result.path is not None:
            run.emit("saved", path=result.path, env_id=result.env_id)
    run.emit("done", result=result)
    return result


def _not_saved(result: GenerationResult, exc: OSError) -> OSError:
    """The error for a run whose save failed with ``exc``, once its work is kept in a folder
    of its own (``exc`` itself when not even that can be written)."""
    saved = result.path
    try:
        folder = keep_unsaved(result)
    except OSError:
        return exc
    if saved is not None:
        text = f"saved {saved}, but not its transcript: {exc}; the transcript is kept in {folder}"
        stale = transcript_file(saved)  # a replaced reference's, which the new meta names
        if stale.is_file():
            with contextlib.suppress(OSError):
                stale.unlink()
                text += f" (the replaced reference's {stale.name} beside it was deleted)"
    else:
        text = f"{exc}; nothing is lost: the reference, program and transcript are in {folder}"
    err = RunNotSavedError(text)
    err.result, err.folder, err.transcript_path = result, folder, result.transcript_path
    return err


def _loop(run: RunState, result: GenerationResult, spec: RobotSpec) -> None:
    """Plan, code, check and repair; fills ``result`` as it goes."""
    request = result.request
    options = request.options
    prompt, config, frames = request.prompt, options.config, options.frames
    name, proposer_aerial = request.name, request.aerial
    plans = PlanHistory(result)
    suite = None
    if result.mode == "harness":
        reply = run.call(
            agents.planner_request(prompt, spec, config=config, aerial=proposer_aerial)
        )
        plan = agents.parse_plan(agents.mark_cut_off(reply, run.last_stop_reason, "plan"))
        plans.add(plan, "planner", None)
        if name is None:
            # overwrite applies to explicit names only
            name = free_skill_name(spec.name, plan.name or agents.name_from_prompt(prompt), False)
        result.skill = name
        run.emit("plan", name=name, plan=plan.text)
        if config == "C5":
            suite = _propose_skill_tests(run, result, spec, plan.text)
    else:  # direct mode: the coder's NAME line names the skill (provisionally the prompt's words)
        result.skill = name or agents.name_from_prompt(prompt)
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

    n_attempts = options.max_attempts
    llm_request = agents.coder_request(
        prompt, spec, plans.text, config=config, skill_tests=skill_src
    )
    program: str | None = None
    for attempt in range(n_attempts):
        t0 = time.perf_counter()
        reply = run.call(llm_request, attempt)
        stop = run.last_stop_reason
        if attempt > 0:  # a modifier reply: it may revise the plan along with the program
            revised, reply = agents.split_revised_plan(reply)
            if revised is not None:
                plans.add(agents.parse_plan(revised), "modifier", attempt)
                run.emit("plan_revised", index=attempt, plan=plans.text)
        if name is None:  # direct mode: the coder's NAME line, else the prompt's words
            base = agents.reply_name(reply) or agents.name_from_prompt(prompt)
            name = free_skill_name(spec.name, base, False)
            result.skill = name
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
        if report.reference is not None:  # keep the last executable reference
            result.reference = report.reference
        if candidate is not None:
            result.program = candidate
            plans.follow()  # the run's plan is the plan its final program follows
        record = Attempt(
            index=attempt,
            program=candidate,
            report=report.to_dict(),
            summary=report.summary(),
            seconds=time.perf_counter() - t0,
            tokens=run.attempt_tokens(attempt),
            plan_version=plans.version,
            aerial=decision.to_dict(),
            stop_reason=stop,
            unclosed_program=unclosed,
        )
        result.attempts.append(record)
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
        sampled = report.reference.num_frames if report.reference is not None else None
        report_text = agents.feedback_report(
            report, sampled or frames or MIN_FRAMES, note, candidate, program, unclosed, stop
        )
        if unclosed is not None:
            program = unclosed
        t_diag = time.perf_counter()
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
        feedback = agents.mark_cut_off(feedback, run.last_stop_reason, "diagnosis")
        record.diagnosis = feedback
        record.tokens = run.attempt_tokens(attempt)
        record.seconds += time.perf_counter() - t_diag
        llm_request = agents.modifier_request(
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


def _propose_skill_tests(
    run: RunState, result: GenerationResult, spec: RobotSpec, plan: str
) -> Any:
    """C5: ask for skill-specific tests; returns a SkillTestSuite or None (recorded why)."""
    from reference_gen.validation.skill_tests import SkillTestSuite

    reply = run.call(agents.unit_test_proposer_request(result.prompt, spec, plan))
    try:
        suite = SkillTestSuite(agents.extract_python(reply), spec)
    except ValueError as exc:  # ReplyFormatError included: C5 then runs as C4
        result.skill_test_error = str(exc)
        run.emit("skill_tests", names=[], error=str(exc))
        return None
    result.skill_tests = suite.source
    result.skill_test_names = list(suite.names)
    run.emit("skill_tests", names=list(suite.names), error=None)
    return suite


def _finish(run: RunState, result: GenerationResult, t_start: float) -> None:
    """Close the record: time, tokens, the finish stamp."""
    result.seconds = time.perf_counter() - t_start
    result.tokens = run.tokens()
    result.tokens_by_role = run.by_role
    result.finished = now_iso()
