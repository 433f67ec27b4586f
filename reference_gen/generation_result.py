"""The record of one generation run, and its bookkeeping on disk.

:class:`GenerationResult` is what :func:`reference_gen.harness.run_generation` (and
:func:`~reference_gen.harness.generate`) returns: the :class:`GenerationRequest` it ran, every
LLM call, every :class:`Attempt` (program, unit-test report, the diagnosis of its failure,
tokens, seconds), the plan versions and the outcome. It is the run's one record: the
transcript written beside the reference is :meth:`GenerationResult.to_transcript`, built from
it when written. This module also saves the reference to the user registry
(:func:`save_result`) and picks free skill names (:func:`free_skill_name`, which asks the
registry's :func:`mimic_envs.references.find`). A run that cannot save is refused before it
starts (:func:`unwritable_folder_error`); one whose save still fails keeps its work in a folder
of its own under the temporary folder (:func:`keep_unsaved`).
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mimic_envs.ground.files import (
    json_default,
    set_file_mode,
    write_json_atomic,
    write_text_atomic,
)
from mimic_envs.references import (
    ReferenceExistsError,
    SkillNameCaseError,
    case_twin,
    env_id,
    find,
    mimic_home,
    refuse_case_twin,
    save,
    user_reference_dir,
    write_npz_atomic,
)
from mimic_envs.references.registry import exists_message
from mimic_envs.references.skill_names import refuse_reserved
from mimic_envs.robots import RobotSpec
from reference_gen.generation_request import GenerationRequest

if TYPE_CHECKING:
    from mimic_envs.references import Reference
    from reference_gen.agents.replies import Plan

TRANSCRIPT_VERSION = 3
"""3: every attempt records the ``diagnosis`` of its failure and its ``tokens``, and the
transcript holds the ``request`` it ran. 2: ``plan`` is the plan the final program follows;
``plans`` lists every version (planner, then modifier revisions) and each attempt records its
``plan_version``, ``aerial`` decision and ``stop_reason`` (and ``unclosed_program`` when its
code block was not closed)."""


class RunNotSavedError(OSError):
    """A run finished but saving it to the user registry failed; nothing is lost: its
    reference, program and transcript are kept in ``folder`` (:func:`keep_unsaved`).

    Attributes:
        result: the run's :class:`GenerationResult` (``path`` None: not in the registry).
        folder: where the run is kept.
        transcript_path: the kept transcript (the CLI's error line names it).
    """

    result: GenerationResult
    folder: Path
    transcript_path: Path | None


@dataclass
class Attempt:
    """One checked program of a run: attempt 0 is the coder's, attempt ``i >= 1`` the program
    after the ``i``-th repair loop (diagnosis + modifier)."""

    index: int
    program: str | None
    """The program checked (None where the reply had no usable code block)."""
    report: dict[str, Any]
    """Its unit-test report (the JSON contract of :class:`~reference_gen.UnitTestReport`)."""
    summary: str
    """The report in a few lines, as the agents and the CLI print it."""
    seconds: float = 0.0
    """Time to obtain and check the program (the LLM call included), s."""
    tokens: dict[str, int] = field(default_factory=lambda: {"input": 0, "output": 0})
    """Tokens of the calls made for this attempt: the reply carrying its program and, when it
    failed, the diagnosis of that failure."""
    diagnosis: str | None = None
    """The diagnosis agent's reading of this attempt's failure (None when it passed or was the
    last one)."""
    plan_version: int | None = None
    """Index into :attr:`GenerationResult.plans` of the plan it follows."""
    aerial: dict[str, Any] = field(default_factory=dict)
    """The aerial decision it was checked under (``used``, ``source``, ``program``)."""
    stop_reason: str | None = None
    """The LLM's ``stop_reason`` for the reply carrying the program (``max_tokens``: cut off)."""
    unclosed_program: str | None = None
    """The body of a code block the reply did not close (it ran out of tokens)."""

    @property
    def passed(self) -> bool:
        return bool(self.report.get("passed"))

    def to_dict(self) -> dict[str, Any]:
        """The transcript's entry for this attempt."""
        entry: dict[str, Any] = {
            "index": self.index,
            "program": self.program,
            "plan_version": self.plan_version,
            "aerial": self.aerial,
            "stop_reason": self.stop_reason,
            "report": self.report,
            "summary": self.summary,
            "diagnosis": self.diagnosis,
            "tokens": dict(self.tokens),
            "seconds": round(self.seconds, 3),
        }
        if self.unclosed_program is not None:
            entry["unclosed_program"] = self.unclosed_program
        return entry


@dataclass
class GenerationResult:
    """The record of one run of :func:`~reference_gen.harness.run_generation`."""

    request: GenerationRequest
    """What the run was asked to do (prompt, robot, name, options)."""
    model: str
    """The model id used (resolved from the request, the environment or the default)."""
    backend: str
    """``"anthropic"``, ``"offline"``, ``"custom"`` (a client passed in) or the name given."""
    skill: str = ""
    """The skill name: the request's, else the planner's / coder's, made free in the registry."""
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
    plan_version: int | None = None
    """Index of ``plan`` in ``plans``."""
    plans: list[dict[str, Any]] = field(default_factory=list)
    """Every plan version: ``{"source": "planner" | "modifier", "attempt", "aerial", "text"}``."""
    attempts: list[Attempt] = field(default_factory=list)
    """Every checked program, in order."""
    calls: list[dict[str, Any]] = field(default_factory=list)
    """Every LLM request and its reply, usage and time
    (:class:`reference_gen.agents.calls.RunState`)."""
    skill_tests: str | None = None
    """The C5 skill-test program, when one was proposed and accepted."""
    skill_test_names: list[str] = field(default_factory=list)
    """The ``check_<name>`` tests of ``skill_tests``."""
    skill_test_error: str | None = None
    """Why the proposed skill tests were not used (C5 then runs as C4)."""
    tokens: dict[str, int] = field(default_factory=dict)
    """``{"input", "output", "total", "calls"}`` summed over every call's ``usage``."""
    tokens_by_role: dict[str, dict[str, int]] = field(default_factory=dict)
    """The same per agent role."""
    started: str = ""
    """UTC start time, ISO 8601."""
    finished: str | None = None
    seconds: float = 0.0
    path: Path | None = None
    """The saved reference file (None when not saved)."""
    transcript_path: Path | None = None
    env_id: str | None = None
    """``Mimic<Robot>-<Skill>-v0``, set when the reference was saved to the registry."""

    @property
    def prompt(self) -> str:
        return self.request.prompt

    @property
    def robot(self) -> str:
        return self.request.robot

    @property
    def mode(self) -> str:
        return self.request.options.mode

    @property
    def config(self) -> str:
        return self.request.options.config

    @property
    def max_loops(self) -> int:
        return self.request.options.max_loops

    @property
    def reports(self) -> list[dict[str, Any]]:
        """The unit-test report (JSON contract) of every attempt."""
        return [a.report for a in self.attempts]

    @property
    def programs(self) -> list[str | None]:
        """The program of every attempt (None where the reply had no code block)."""
        return [a.program for a in self.attempts]

    @property
    def passed_by_loop(self) -> list[bool]:
        """Cumulative success after ``i`` loops, for ``i = 0 .. max_loops`` (paper's table)."""
        n = self.request.options.max_attempts
        at = self.passed_at_loop
        return [at is not None and at <= i for i in range(n)]

    @property
    def transcript(self) -> dict[str, Any]:
        """The run's transcript (:meth:`to_transcript`)."""
        return self.to_transcript()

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

    def to_transcript(self) -> dict[str, Any]:
        """Everything the run did, as the JSON transcript saved beside the reference: the
        request, every call, every attempt, every plan version and the outcome."""
        if self.skill_tests is not None:
            skill_tests: dict[str, Any] | None = {
                "source": self.skill_tests,
                "names": list(self.skill_test_names),
            }
        elif self.skill_test_error is not None:
            skill_tests = {"source": None, "error": self.skill_test_error}
        else:
            skill_tests = None
        options = self.request.options
        return {
            "version": TRANSCRIPT_VERSION,
            "request": self.request.to_dict(),
            "prompt": self.prompt,
            "robot": self.robot,
            "skill": self.skill or None,
            "mode": self.mode,
            "config": self.config,
            "backend": self.backend,
            "model": self.model,
            "max_loops": self.max_loops,
            "token_budget": options.token_budget,
            "started": self.started,
            "finished": self.finished,
            "seconds": round(self.seconds, 3),
            "plan": self.plan,
            "plan_version": self.plan_version,
            "plans": self.plans,
            "skill_tests": skill_tests,
            "calls": self.calls,
            "attempts": [a.to_dict() for a in self.attempts],
            "passed": self.passed,
            "passed_at_loop": self.passed_at_loop,
            "loops_used": self.loops_used,
            "stop_reason": self.stop_reason,
            "tokens": dict(self.tokens),
            "tokens_by_role": self.tokens_by_role,
            "reference_path": str(self.path) if self.path else None,
            "env_id": self.env_id,
        }


# --------------------------------------------------------------------------- plans


class PlanHistory:
    """The plan versions of a run (``result.plans``): the planner's, then each one a modifier
    returned.

    ``text`` / ``aerial`` are the current plan's; :meth:`follow` marks the current plan as
    the one the run's latest program follows (``result.plan`` and ``result.plan_version``).
    """

    def __init__(self, result: GenerationResult) -> None:
        self.result = result
        self.text: str | None = None
        self.aerial: bool | None = None

    @property
    def version(self) -> int | None:
        """Index of the current plan in ``result.plans`` (None without a plan)."""
        return len(self.result.plans) - 1 if self.result.plans else None

    def add(self, plan: Plan, source: str, attempt: int | None) -> None:
        """A new plan version (``source`` ``"planner"`` or ``"modifier"``) becomes current."""
        self.text, self.aerial = plan.text, plan.aerial
        self.result.plans.append(
            {"source": source, "attempt": attempt, "aerial": plan.aerial, "text": plan.text}
        )
        if len(self.result.plans) == 1:
            self.follow()

    def follow(self) -> None:
        """The current plan is the one the run's latest program follows."""
        self.result.plan = self.text
        self.result.plan_version = self.version


# --------------------------------------------------------------------------- names


def env_id_for(spec: RobotSpec, skill: str) -> str:
    """The Gymnasium id of a reference: ``Mimic<Robot>-<Skill>-v0``."""
    return env_id(spec.name, skill)


def free_skill_name(robot: str, base: str, overwrite: bool) -> str:
    """``base``, or ``base2``, ``base3``, ... when taken (``base`` itself when ``overwrite``,
    unless it differs only in case from another reference, which no save may take)."""

    def taken(name: str) -> bool:
        return case_twin(robot, name) is not None or (
            not overwrite and find(robot, name) is not None
        )

    if not taken(base):
        return base
    k = 2
    while taken(f"{base}{k}"):
        k += 1
    return f"{base}{k}"


def taken_name_error(robot: str, skill: str, flag: str) -> ReferenceExistsError | None:
    """The error to raise before saving ``robot``/``skill`` without ``flag`` (the caller's
    overwrite switch), or ``None`` when the name is free; its message is the registry's
    (:func:`mimic_envs.references.registry.exists_message`), naming ``mimic remove`` as the way
    back to a shadowed built-in.

    Raises:
        ValueError: the name is not CamelCase, or reserved.
    """
    refuse_reserved(skill)
    refuse_case_twin(robot, skill)  # whatever flag says (one file on macOS, Windows)
    existing = find(robot, skill)  # the user's file, else the built-in; ValueError if not CamelCase
    if existing is None:
        return None
    remove = f"`mimic remove {skill} --robot {robot}`"
    return ReferenceExistsError(exists_message(robot, skill, existing, flag=flag, remove=remove))


def unwritable_folder_error(robot: str, flag: str) -> OSError | None:
    """The error to raise before a run that saves ``robot`` references when the user
    registry's folder for them cannot be written, or ``None`` when it can: the folder is
    created and a file is created in it (exclusively) and removed again. ``flag`` is the
    caller's switch for not saving, named as the other fix.

    The error is of the class the file system raised (``NotADirectoryError``,
    ``PermissionError``, ``FileExistsError``, ``OSError``), with one line naming the folder,
    why and the fix.
    """
    folder = user_reference_dir() / robot
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".mimic-write-check.", suffix=".tmp", dir=folder)
    except OSError as exc:
        why = _why_unwritable(folder, exc)
        home = os.environ.get("MIMIC_HOME")
        where = f"MIMIC_HOME={home}" if home else f"MIMIC_HOME (default {mimic_home()})"
        return type(exc)(
            f"cannot save references to {folder}: {why}; point {where} at a folder you can "
            f"write to (export MIMIC_HOME=/path/to/folder), or pass {flag}"
        )
    os.close(fd)
    os.unlink(probe)
    return None


def _why_unwritable(folder: Path, exc: OSError) -> str:
    """Why ``folder`` could not be created or written, in words."""
    for p in (folder, *folder.parents):
        if p.is_symlink() and not p.exists():
            return f"{p} is a symbolic link to {os.readlink(p)}, which does not exist"
        if p.exists():
            if not p.is_dir():
                return f"{p} is a file, not a folder"
            break
    return exc.strerror or str(exc)


def now_iso() -> str:
    """The current UTC time, ISO 8601 to the second (transcript time stamps)."""
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


# --------------------------------------------------------------------------- saving


def _reference_to_save(result: GenerationResult) -> Reference | None:
    """The run's reference with the meta it is saved with (None when there is none)."""
    ref = result.reference
    if ref is None:
        return None
    return ref.with_meta(
        skill=result.skill,
        tokens=result.tokens,
        transcript=f"{result.skill}.transcript.json",
        program=result.program if result.passed else ref.meta.get("program"),
    )


def save_result(result: GenerationResult, spec: RobotSpec) -> None:
    """Save the run's reference to the user registry (when it passed, or the request's
    ``save_failed``). ``overwrite`` applies to an explicit name only; a derived name that
    appeared meanwhile moves on to the next free one."""
    options = result.request.options
    named = result.request.named
    overwrite = options.overwrite and named
    ref = _reference_to_save(result)
    if ref is None or not (result.passed or options.save_failed):
        return
    for _ in range(20):
        try:
            result.path = save(ref, skill=result.skill, overwrite=overwrite)
            break
        except SkillNameCaseError as exc:
            if named:
                result.stop_reason += f" (not saved: {exc})"
                return
            result.skill = free_skill_name(spec.name, result.skill, False)
            ref = ref.with_meta(skill=result.skill, transcript=f"{result.skill}.transcript.json")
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


def write_transcript(result: GenerationResult) -> None:
    """Write :meth:`GenerationResult.to_transcript` next to the reference (or under
    ``failed/`` when none was saved); nothing when the request does not save."""
    if not result.request.options.save:
        return
    skill = result.skill or "Unnamed"
    folder = user_reference_dir() / result.robot
    if result.path is not None:
        target = folder / f"{skill}.transcript.json"
        result.transcript_path = write_json_atomic(target, result.to_transcript(), indent=1)
        return
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y%m%dT%H%M%S")
    result.transcript_path = _write_new_json(
        folder / "failed", f"{skill}-{stamp}", ".transcript.json", result.to_transcript()
    )


def keep_unsaved(result: GenerationResult) -> Path:
    """Keep a run that could not be saved to the registry: its reference (``<Skill>.npz``),
    program (``<Skill>.py``) and transcript (``<Skill>.transcript.json``, which becomes
    ``result.transcript_path``), those it has, written to a new folder
    ``mimic-unsaved-<Skill>-<UTC stamp>-<random>`` under :func:`tempfile.gettempdir`.

    Returns:
        The folder.

    Raises:
        OSError: not even the temporary folder can be written.
    """
    skill = result.skill or "Unnamed"
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y%m%dT%H%M%SZ")
    folder = Path(tempfile.mkdtemp(prefix=f"mimic-unsaved-{skill}-{stamp}-"))
    ref = _reference_to_save(result)
    if ref is not None:
        write_npz_atomic(ref, folder / f"{skill}.npz")
    if result.program is not None:
        write_text_atomic(folder / f"{skill}.py", result.program)
    result.transcript_path = write_json_atomic(
        folder / f"{skill}.transcript.json", result.to_transcript(), indent=1
    )
    return folder


def _write_new_json(folder: Path, stem: str, suffix: str, payload: Any) -> Path:
    """Write ``payload`` as JSON to a file of its own in ``folder``: ``<stem><suffix>``, or
    ``<stem>-2<suffix>``, ``-3``, ... when taken, returning its path.

    The file is written in full to a temporary file and then hard-linked to its name, which
    fails rather than replaces when the name exists (as
    :func:`mimic_envs.references.write_npz_atomic` does): runs failing in the same second, in
    one process or several, each keep their transcript.
    """
    folder.mkdir(parents=True, exist_ok=True)
    data = (json.dumps(payload, indent=1, default=json_default) + "\n").encode("utf-8")
    fd, tmp_name = tempfile.mkstemp(prefix=f".{stem}.", suffix=".tmp", dir=folder)
    tmp = Path(tmp_name)
    try:
        set_file_mode(fd, tmp)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        for k in range(1, 1000):
            target = folder / (f"{stem}{suffix}" if k == 1 else f"{stem}-{k}{suffix}")
            if _link_new(tmp, target):
                return target
    finally:
        tmp.unlink(missing_ok=True)
    raise FileExistsError(f"no free transcript name for {stem} in {folder}; remove old ones")


def _link_new(tmp: Path, target: Path) -> bool:
    """Give ``tmp``'s content the name ``target`` unless it exists; whether it did."""
    try:
        os.link(tmp, target)
        return True
    except FileExistsError:
        return False
    except OSError:  # file systems without hard links: exclusive create, then copy
        try:
            with open(target, "xb") as fh:
                fh.write(tmp.read_bytes())
        except FileExistsError:
            return False
        return True
