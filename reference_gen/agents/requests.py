"""The LLM agents of MimicAgent: request builders and reply parsers.

Each agent is a role, a system prompt and a user-message template, all in
``reference_gen/agents/prompts/*.md`` (readable Markdown with ``{{placeholder}}`` slots). Every
request's system prompt starts with the line ``ROLE: <role>`` (docs/design.md) so logs and test
doubles can tell the calls apart. Roles (paper, "Agentic Motion Synthesis Pipeline" and
"Automatic Skill Generation"):

=================== =====================================================================
role                produces
=================== =====================================================================
planner             the motion plan (``NAME:`` line, intent, phases and contacts, ...)
coder               the trajectory program, one ```python block
diagnosis           natural-language feedback on the failure modes (no code)
modifier            the revised program, one ```python block
skill_proposer      new skills as one ```json block
unit_test_proposer  skill-specific checks (C5), one ```python block
=================== =====================================================================

Replies are parsed strictly: a reply without exactly one ```python block raises
:class:`ReplyFormatError`, whose message is fed back to the agents like a failed unit test.
The parsers live in :mod:`reference_gen.agents.replies`; their names are re-exported here.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from functools import cache
from importlib import resources
from typing import TYPE_CHECKING, Any

from mimic_envs.robots import RobotSpec
from reference_gen.agents.replies import (
    SKILL_NAME,
    TAXONOMY,
    Plan,
    Proposal,
    ReplyFormatError,
    UnclosedBlockError,
    camel_case,
    code_blocks,
    extract_json,
    extract_python,
    mark_cut_off,
    name_from_prompt,
    parse_plan,
    parse_proposals,
    plan_aerial,
    reply_name,
    split_revised_plan,
)
from reference_gen.agents.robot_facts import robot_context
from reference_gen.agents.unit_test_rules import (
    contact_cm,
    contact_rule,
    contract_rules,
    planted_speed,
    unit_test_rows,
)
from reference_gen.library.taxonomy import CATEGORIES
from reference_gen.sandbox.policy import SandboxLimits
from reference_gen.validation.continuity import CLOSURE_TOLERANCE, JUMP_BOUNDS
from reference_gen.validation.unit_tests import UnitTestSettings

if TYPE_CHECKING:
    from reference_gen.validation.report import UnitTestReport

__all__ = [
    "MAX_TOKENS",
    "ROLES",
    "SKILL_NAME",
    "TAXONOMY",
    "Plan",
    "Proposal",
    "ReplyFormatError",
    "Request",
    "UnclosedBlockError",
    "camel_case",
    "code_blocks",
    "coder_request",
    "diagnosis_request",
    "extract_json",
    "extract_python",
    "feedback_report",
    "format_report",
    "load_prompt",
    "mark_cut_off",
    "modifier_request",
    "name_from_prompt",
    "parse_plan",
    "parse_proposals",
    "plan_aerial",
    "planner_request",
    "render",
    "reply_name",
    "robot_context",
    "skill_proposer_request",
    "split_revised_plan",
    "unit_test_context",
    "unit_test_proposer_request",
]

ROLES: tuple[str, ...] = (
    "planner",
    "coder",
    "diagnosis",
    "modifier",
    "skill_proposer",
    "unit_test_proposer",
)

MAX_TOKENS: dict[str, int] = {
    "planner": 6000,
    "coder": 16000,
    "diagnosis": 4000,
    "modifier": 16000,
    "skill_proposer": 8000,
    "unit_test_proposer": 4000,
}
"""Default ``max_tokens`` per role (kept below the SDK's non-streaming limit)."""

_TAG_NOTES = {
    "go2w": (
        "Active wheel-driven: the wheels produce the motion (rolling, skating, drifting, "
        "spinning on wheels); Passive limb-driven: the legs produce it with the wheels locked "
        "like feet (gaits, jumps, flips, poses); Hybrid: both in one skill."
    ),
    "go2": "The Go2 has no wheels, so every skill is limb-driven.",
}


@dataclass(frozen=True)
class Request:
    """One agent call, exactly as sent to ``client.messages.create`` (plus its role)."""

    role: str
    system: str
    messages: tuple[dict[str, str], ...]
    max_tokens: int

    def create_kwargs(self, model: str) -> dict[str, Any]:
        """Keyword arguments of ``client.messages.create``."""
        return {
            "model": model,
            "max_tokens": self.max_tokens,
            "system": self.system,
            "messages": [dict(m) for m in self.messages],
        }

    @property
    def user_text(self) -> str:
        """The (last) user message."""
        return self.messages[-1]["content"]


# --------------------------------------------------------------------------- templates


@cache
def load_prompt(name: str) -> str:
    """The text of ``reference_gen/agents/prompts/<name>.md``.

    Raises:
        FileNotFoundError: no such prompt file (the message lists the available ones).
    """
    folder = resources.files("reference_gen.agents") / "prompts"
    path = folder / f"{name}.md"
    if not path.is_file():
        known = sorted(p.name[:-3] for p in folder.iterdir() if p.name.endswith(".md"))
        raise FileNotFoundError(
            f"no prompt template {name!r} in reference_gen/agents/prompts; "
            f"available: {', '.join(known)}"
        )
    return path.read_text(encoding="utf-8")


_PLACEHOLDER = re.compile(r"\{\{\s*([a-z_][a-z0-9_]*)\s*\}\}")


def render(template: str, **values: Any) -> str:
    """Fill ``{{name}}`` placeholders; values are inserted verbatim (never re-expanded).

    Raises:
        KeyError: a placeholder has no value, or a value has no placeholder (the template and
            the code have drifted apart).
    """
    used = set(_PLACEHOLDER.findall(template))
    missing = sorted(used - values.keys())
    extra = sorted(values.keys() - used)
    if missing or extra:
        raise KeyError(
            f"prompt template placeholders do not match: missing values for {missing}, "
            f"values without placeholder {extra}"
        )
    return _PLACEHOLDER.sub(lambda m: str(values[m.group(1)]), template)


def _system(role: str, template: str, **values: Any) -> str:
    return f"ROLE: {role}\n\n" + render(load_prompt(template), **values).strip() + "\n"


def unit_test_context(
    spec: RobotSpec,
    config: str,
    skill_tests: str | None = None,
    settings: UnitTestSettings | None = None,
) -> str:
    """The unit-test description for the agents, for configuration ``config``."""
    rows = unit_test_rows(spec, config, settings)
    if not rows:
        rows.append("- none: configuration C0 only requires the program to execute.")
    if config == "C5" and skill_tests:
        rows.append(
            "- Skill-specific tests (C5), written for this skill; each `check_<name>(ref)` must "
            "return passed=True:\n\n```python\n" + skill_tests.strip() + "\n```"
        )
    return render(load_prompt("unit_tests"), config=config, test_table="\n".join(rows))


def _shared(spec: RobotSpec, config: str, skill_tests: str | None) -> dict[str, str]:
    return {
        "robot_description": robot_context(spec),
        "program_contract": render(
            load_prompt("program_contract"),
            contact_rule=contact_rule(),
            contact_cm=contact_cm(),
            planted=planted_speed(),
            checked_rules=contract_rules(spec, config),
            cpu_s=f"{SandboxLimits().cpu_s:g}",
            **_structural_bounds(),
        ).strip(),
        "unit_tests": unit_test_context(spec, config, skill_tests),
    }


def _structural_bounds() -> dict[str, str]:
    """The executor's jump and closure bounds, as the program contract prints them."""
    return {
        "jump_speed": f"{JUMP_BOUNDS['base_speed']:g}",
        "jump_joint_factor": f"{JUMP_BOUNDS['joint_factor']:g}",
        "closure_cm": f"{CLOSURE_TOLERANCE['height'] * 100:g}",
        "closure_deg": f"{math.degrees(CLOSURE_TOLERANCE['angle']):.1f}",
    }


def _user(template: str, **values: Any) -> tuple[dict[str, str], ...]:
    return ({"role": "user", "content": render(load_prompt(template), **values).strip()},)


# --------------------------------------------------------------------------- requests


def planner_request(
    prompt: str, spec: RobotSpec, *, config: str = "C4", aerial: bool | None = None
) -> Request:
    """The planner call: robot model + program API + unit tests -> motion plan.

    ``aerial`` is the skill proposer's flag, when the skill came from the proposer.
    """
    note = ""
    if aerial is not None:
        note = (
            "The skill proposer marked this skill as "
            + (
                "aerial: it has flight phases (all four legs in the air at once)."
                if aerial
                else "not aerial: no flight phase (always at least one leg on the ground)."
            )
            + "\n\n"
        )
    return Request(
        "planner",
        _system("planner", "planner_system", **_shared(spec, config, None)),
        _user(
            "planner_user",
            robot_name=spec.env_name,
            robot=spec.name,
            skill_prompt=prompt,
            proposer_note=note,
        ),
        MAX_TOKENS["planner"],
    )


def coder_request(
    prompt: str,
    spec: RobotSpec,
    plan: str | None,
    *,
    config: str = "C4",
    skill_tests: str | None = None,
) -> Request:
    """The coder call; ``plan=None`` is the paper's direct (zero-shot) baseline."""
    system = _system("coder", "coder_system", **_shared(spec, config, skill_tests))
    if plan is None:
        user = _user(
            "coder_direct_user", robot_name=spec.env_name, robot=spec.name, skill_prompt=prompt
        )
    else:
        user = _user(
            "coder_user", robot_name=spec.env_name, robot=spec.name, skill_prompt=prompt, plan=plan
        )
    return Request("coder", system, user, MAX_TOKENS["coder"])


def diagnosis_request(
    prompt: str,
    spec: RobotSpec,
    plan: str | None,
    program: str | None,
    report: str,
    *,
    attempt: int,
    max_attempts: int,
    config: str = "C4",
    skill_tests: str | None = None,
) -> Request:
    """The diagnosis call: skill, plan, code and unit-test report -> natural-language feedback.

    ``attempt`` is 1-based (the failed attempt's number).
    """
    return Request(
        "diagnosis",
        _system("diagnosis", "diagnosis_system", **_shared(spec, config, skill_tests)),
        _user(
            "diagnosis_user",
            robot_name=spec.env_name,
            robot=spec.name,
            skill_prompt=prompt,
            plan=plan or "(no plan)",
            program=program or "(no program: the reply contained no usable code block)",
            report=report,
            attempt=attempt,
            max_attempts=max_attempts,
        ),
        MAX_TOKENS["diagnosis"],
    )


def modifier_request(
    prompt: str,
    spec: RobotSpec,
    plan: str | None,
    program: str | None,
    report: str,
    feedback: str,
    *,
    next_attempt: int,
    max_attempts: int,
    config: str = "C4",
    skill_tests: str | None = None,
) -> Request:
    """The modifier call: program + report + diagnosis -> revised program."""
    return Request(
        "modifier",
        _system("modifier", "modifier_system", **_shared(spec, config, skill_tests)),
        _user(
            "modifier_user",
            robot_name=spec.env_name,
            robot=spec.name,
            skill_prompt=prompt,
            plan=plan or "(no plan)",
            program=program
            or "(no previous program: the last reply contained no usable code block; write the "
            "complete program from scratch)",
            report=report,
            feedback=feedback,
            next_attempt=next_attempt,
            max_attempts=max_attempts,
        ),
        MAX_TOKENS["modifier"],
    )


def unit_test_proposer_request(prompt: str, spec: RobotSpec, plan: str | None) -> Request:
    """The C5 call: skill + plan -> skill-specific ``check_<name>(ref)`` functions."""
    return Request(
        "unit_test_proposer",
        _system(
            "unit_test_proposer", "unit_test_proposer_system", robot_description=robot_context(spec)
        ),
        _user(
            "unit_test_proposer_user",
            robot_name=spec.env_name,
            robot=spec.name,
            skill_prompt=prompt,
            plan=plan or "(no plan)",
        ),
        MAX_TOKENS["unit_test_proposer"],
    )


def skill_proposer_request(
    spec: RobotSpec,
    count: int,
    already: list[tuple[str, str]],
    *,
    tag_counts: dict[str, int] | None = None,
    category_counts: dict[str, int] | None = None,
    problem: str | None = None,
) -> Request:
    """The skill-proposer call; ``already`` lists earlier (name, label) pairs to avoid.

    ``tag_counts`` / ``category_counts`` are the proposals so far per regime and per category;
    the request then asks for the under-represented ones. ``problem`` is why the previous
    reply could not be used (a parse error), told to the agent so that it does better.
    """
    tags = TAXONOMY.get(spec.name, TAXONOMY["go2w"])
    listing = "\n".join(f"{name} ({tag})" for name, tag in already) or "(none)"
    balance = ""
    if tag_counts and len(tags) > 1:
        counts = ", ".join(f"{t}: {tag_counts.get(t, 0)}" for t in tags)
        balance += f"Proposed so far per regime: {counts}. "
    if category_counts:
        counts = ", ".join(f"{c}: {category_counts.get(c, 0)}" for c in CATEGORIES)
        balance += f"Proposed so far per category: {counts}. "
    if balance:
        balance += "Cover every regime and category; favour the ones with few skills.\n\n"
    categories = "\n".join(f'  - "{name}": {what}' for name, what in CATEGORIES.items())
    user = _user(
        "skill_proposer_user",
        robot_name=spec.env_name,
        robot=spec.name,
        count=count,
        already_proposed=listing,
        balance_note=balance,
    )
    if problem:
        text = f"{user[0]['content']}\n\nYour previous reply could not be used: {problem}"
        user = ({"role": "user", "content": text},)
    return Request(
        "skill_proposer",
        _system(
            "skill_proposer",
            "skill_proposer_system",
            robot_description=robot_context(spec),
            tags=", ".join(f'"{t}"' for t in tags),
            tag_notes=_TAG_NOTES.get(spec.name, ""),
            categories=categories,
        ),
        user,
        MAX_TOKENS["skill_proposer"],
    )


# --------------------------------------------------------------------------- feedback text


def format_report(report: UnitTestReport, frames: int = 150) -> str:
    """The unit-test report as text for the diagnosis and modifier agents."""
    text = report.summary(figures=False)
    err = report.error
    if err is not None:
        where = []
        if err.function:
            where.append(f"function: {err.function}")
        if err.line:
            where.append(f"line: {err.line}")
        text += f"\nerror kind: {err.kind}" + (f" ({', '.join(where)})" if where else "")
    else:
        text += f"\n(frame k of the {frames} frames is phi = k / {frames - 1})"
    return text


def feedback_report(
    report: UnitTestReport,
    frames: int,
    aerial: str,
    candidate: str | None,
    program: str | None,
    unclosed: str | None,
    stop: str | None,
) -> str:
    """A failed attempt's report as the diagnosis and modifier read it.

    Args:
        report: the attempt's unit-test report.
        frames: keyframes of the reference.
        aerial: the AERIAL-mismatch note (:func:`reference_gen.aerial.aerial_note`), or "".
        candidate: the attempt's program (None when the reply had no usable one).
        program: the program shown to the agents.
        unclosed: the content of an unclosed ```python block, when that was the failure.
        stop: the reply's ``stop_reason``.
    """
    text = format_report(report, frames)
    if aerial:
        text += "\n" + aerial
    if unclosed is not None:
        if stop in ("end_turn", "stop_sequence"):
            text += (
                "\n(The program shown is the content of the unclosed ```python block. The reply "
                f"was complete: the model ended its turn normally (stop_reason {stop!r}) and was "
                "not cut off; only the closing ``` line is missing, so the program itself may "
                "be whole.)"
            )
        elif stop == "max_tokens":
            text += (
                "\n(The program shown is the content of the unclosed ```python block, cut off at "
                "the max_tokens limit: it is incomplete.)"
            )
        else:
            text += (
                "\n(The program shown is the content of the unclosed ```python block; the reply "
                "may have been cut off.)"
            )
    elif candidate is None and program is not None:
        text += (
            "\n(The reply had no usable program; the program shown is the last one that "
            "could be extracted, from an earlier attempt.)"
        )
    return text
