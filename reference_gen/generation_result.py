"""The outcome of one generation run and its bookkeeping on disk.

:class:`GenerationResult` is what :func:`reference_gen.harness.generate` returns. This module
also holds what happens around the loop: the run's transcript (started by
:func:`new_transcript`, closed by :func:`finish_result`, written by :func:`write_transcript`),
saving the reference to the user registry (:func:`save_result`) and skill-name lookups
(:func:`skill_exists`, :func:`free_skill_name`).
"""

from __future__ import annotations

import datetime as _dt
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mimic_envs.ground.files import write_json_atomic
from mimic_envs.references import ReferenceExistsError, env_id, save, user_reference_dir
from mimic_envs.references.registry import BUILTIN_DIR
from mimic_envs.robots import RobotSpec

if TYPE_CHECKING:
    from mimic_envs.references import Reference
    from reference_gen.agents.replies import Plan

TRANSCRIPT_VERSION = 2
"""2: ``plan`` is the plan the final program follows; ``plans`` lists every version (planner,
then modifier revisions) and each attempt records its ``plan_version``, ``aerial`` decision and
``stop_reason`` (and ``unclosed_program`` when its code block was not closed)."""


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
    """The plan that ``program`` follows: the planner's, or a modifier's revision of it."""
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


# --------------------------------------------------------------------------- plans


class PlanHistory:
    """The plan versions of a run: the planner's, then each one a modifier returned.

    ``text`` / ``aerial`` are the current plan's; :meth:`follow` marks the current plan as
    the one the run's latest program follows (``result.plan`` and the transcript's ``plan``).
    """

    def __init__(self, transcript: dict[str, Any], result: GenerationResult) -> None:
        self.transcript = transcript
        self.result = result
        self.versions: list[dict[str, Any]] = transcript.setdefault("plans", [])
        self.text: str | None = None
        self.aerial: bool | None = None

    @property
    def version(self) -> int | None:
        """Index of the current plan in the transcript's ``plans`` (None without a plan)."""
        return len(self.versions) - 1 if self.versions else None

    def add(self, plan: Plan, source: str, attempt: int | None) -> None:
        """A new plan version (``source`` ``"planner"`` or ``"modifier"``) becomes current."""
        self.text, self.aerial = plan.text, plan.aerial
        self.versions.append(
            {"source": source, "attempt": attempt, "aerial": plan.aerial, "text": plan.text}
        )
        if len(self.versions) == 1:
            self.follow()

    def follow(self) -> None:
        """The current plan is the one the run's latest program follows."""
        self.result.plan = self.transcript["plan"] = self.text
        self.transcript["plan_version"] = self.version


# --------------------------------------------------------------------------- names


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


def free_skill_name(robot: str, base: str, overwrite: bool) -> str:
    """``base``, or ``base2``, ``base3``, ... when taken (``base`` itself when ``overwrite``)."""
    if overwrite or skill_exists(robot, base) is None:
        return base
    k = 2
    while skill_exists(robot, f"{base}{k}") is not None:
        k += 1
    return f"{base}{k}"


def now_iso() -> str:
    """The current UTC time, ISO 8601 to the second (transcript time stamps)."""
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


# --------------------------------------------------------------------------- transcript and saving


def new_transcript(
    *,
    prompt: str,
    robot: str,
    skill: str | None,
    mode: str,
    config: str,
    backend: str,
    model: str,
    max_loops: int,
    token_budget: int | None,
) -> dict[str, Any]:
    """The transcript of a run that is starting (calls and attempts are appended later)."""
    return {
        "version": TRANSCRIPT_VERSION,
        "prompt": prompt,
        "robot": robot,
        "skill": skill,
        "mode": mode,
        "config": config,
        "backend": backend,
        "model": model,
        "max_loops": max_loops,
        "token_budget": token_budget,
        "started": now_iso(),
        "plan": None,
        "plan_version": None,
        "plans": [],
        "skill_tests": None,
        "calls": [],
        "attempts": [],
    }


def finish_result(
    result: GenerationResult,
    transcript: dict[str, Any],
    tokens: dict[str, int],
    tokens_by_role: dict[str, dict[str, int]],
    t_start: float,
) -> None:
    """Close a run: fill ``result``'s time and tokens and the transcript's summary fields."""
    result.seconds = time.perf_counter() - t_start
    result.tokens = tokens
    t = transcript
    t.update(
        finished=now_iso(),
        seconds=round(result.seconds, 3),
        skill=result.skill or t.get("skill"),
        passed=result.passed,
        passed_at_loop=result.passed_at_loop,
        loops_used=result.loops_used,
        stop_reason=result.stop_reason,
        tokens=result.tokens,
        tokens_by_role=tokens_by_role,
    )
    result.transcript = t


def save_result(
    result: GenerationResult, spec: RobotSpec, named: bool, overwrite: bool, save_failed: bool
) -> None:
    """Save the run's reference to the user registry (when it passed, or ``save_failed``)."""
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
            result.skill = free_skill_name(spec.name, result.skill, False)
            ref = ref.with_meta(skill=result.skill, transcript=f"{result.skill}.transcript.json")
    else:
        result.stop_reason += " (not saved: no free skill name found)"
        return
    result.reference = ref
    result.env_id = env_id_for(spec, result.skill)
    result.transcript["skill"] = result.skill


def write_transcript(result: GenerationResult, spec: RobotSpec, save: bool) -> None:
    """Write the run's transcript next to its reference (or under ``failed/``)."""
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
