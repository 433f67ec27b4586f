"""The offline LLM backend: answers agent requests from the built-in skill library.

:class:`OfflineClient` has the ``messages.create`` call of an ``anthropic.Anthropic`` client
(docs/design.md, "LLM harness"). It serves the built-in skill library
(:mod:`reference_gen.library.catalogue`, matched by :mod:`reference_gen.library.matching`) for
the prompts it recognises and refuses every other prompt with :class:`OfflinePromptError`.
:func:`reference_gen.agents.llm.make_client` builds it for ``backend="offline"``.
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from typing import Any

from reference_gen.agents.llm_types import Message, text_message
from reference_gen.library.catalogue import SkillRecord, list_skills, load_program
from reference_gen.library.matching import match_prompt
from reference_gen.library.taxonomy import BUILTIN_CATEGORIES

OFFLINE_MODEL = "offline-library"
"""Model name the offline backend reports."""


class OfflinePromptError(LookupError):
    """The offline backend has no built-in program for this prompt."""


_TAG_PATTERNS: dict[str, re.Pattern[str]] = {}


def extract_tag(text: str, tag: str) -> str | None:
    """The text between ``<tag>`` and ``</tag>`` (stripped), or None when absent."""
    pat = _TAG_PATTERNS.get(tag)
    if pat is None:
        pat = re.compile(rf"<{tag}>\s*(.*?)\s*</{tag}>", re.DOTALL)
        _TAG_PATTERNS[tag] = pat
    m = pat.search(text)
    return m.group(1) if m else None


def _role_of(system: Any) -> str:
    text = system if isinstance(system, str) else json.dumps(system, default=str)
    first = text.lstrip().splitlines()[0] if text.strip() else ""
    return first.split(":", 1)[1].strip() if first.startswith("ROLE:") else ""


def _user_text(messages: Sequence[dict[str, Any]]) -> str:
    for msg in reversed(list(messages)):
        if msg.get("role") == "user":
            content = msg.get("content")
            if isinstance(content, str):
                return content
            return "".join(b.get("text", "") for b in content or [] if isinstance(b, dict))
    return ""


def offline_prompt_error(prompt: str, robot: str) -> OfflinePromptError:
    """The error for a prompt the built-in library does not know, naming the way out."""
    known = []
    try:
        known = [r.skill for r in library_records(robot)]
    except Exception:  # the listing is a courtesy; the error must come out regardless
        known = []
    listing = f" (built-in {robot} skills: {', '.join(known)})" if known else ""
    return OfflinePromptError(
        f"the offline backend has no built-in trajectory program for {prompt!r} on {robot}"
        f"{listing}; to generate a new skill set ANTHROPIC_API_KEY and use --backend anthropic"
    )


def library_records(robot: str) -> list[SkillRecord]:
    """Every built-in library record of ``robot``
    (:func:`~reference_gen.library.catalogue.list_skills`).

    Raises:
        ValueError: unknown robot name.
    """
    return list_skills(robot)


def match_library(prompt: str, robot: str) -> SkillRecord | None:
    """The built-in library record matching ``prompt`` on ``robot``, or None."""
    return match_prompt(prompt, robot)


_OFFLINE_SKILL_TEST = """\
import numpy as np


def check_moves(ref):
    \"\"\"The skill moves (a frozen pose is not a skill): joints, base or rotation.\"\"\"
    joints = float(np.max(np.ptp(ref["joint_pos"], axis=0)))
    base = float(np.max(np.ptp(ref["base_pos"], axis=0)))
    turn = float(np.max(np.ptp(ref["base_rot_accum"], axis=0)))
    span = max(joints, base, turn)
    msg = f"largest excursion {span:.3f} (joints {joints:.3f} rad, base {base:.3f} m, "
    msg += f"rotation {turn:.3f} rad; need > 0.02)"
    return span, span > 0.02, msg
"""
"""The offline backend's C5 answer: one generic skill test (it cannot write specific ones)."""


class _OfflineMessages:
    def __init__(self, owner: OfflineClient) -> None:
        self._owner = owner

    def create(
        self,
        *,
        model: str = OFFLINE_MODEL,
        max_tokens: int = 0,
        system: Any = "",
        messages: Sequence[dict[str, Any]] = (),
        **_: Any,
    ) -> Message:
        role = _role_of(system)
        user = _user_text(messages)
        handler = getattr(self._owner, f"_answer_{role}", None)
        if handler is None:
            raise ValueError(
                f"the offline backend cannot answer a request with role {role or '(none)'!r}; "
                "every system prompt must start with 'ROLE: <role>'"
            )
        return text_message(handler(user), model=OFFLINE_MODEL)


class OfflineClient:
    """A client that answers from the built-in skill library instead of an LLM.

    Planner requests get a short canned plan built from the library record, coder and modifier
    requests the library's program in a ```python block, the skill proposer the library's
    skills (only those: it cannot invent new ones), the unit-test proposer one generic check.
    Prompts the library does not recognise raise :class:`OfflinePromptError`, whose message
    tells the user to use the anthropic backend. Token usage is reported as zero.
    """

    model = OFFLINE_MODEL

    def __init__(self) -> None:
        self.messages = _OfflineMessages(self)

    # Each ``_answer_<role>`` takes the user message and returns the reply text.
    @staticmethod
    def _record(user: str) -> Any:
        prompt = extract_tag(user, "skill_prompt") or ""
        robot = extract_tag(user, "robot") or ""
        record = match_library(prompt, robot) if prompt and robot else None
        if record is None:
            raise offline_prompt_error(prompt, robot or "?")
        return record

    def _answer_planner(self, user: str) -> str:
        r = self._record(user)
        return (
            f"NAME: {r.skill}\nAERIAL: {'yes' if r.aerial else 'no'}\n\n"
            "## Intent and stability strategy\n"
            f"Offline plan from the built-in skill library: {r.prompt.strip().rstrip('.')}. "
            "The library's "
            f"hand-written trajectory program for {r.skill} on {r.robot} implements this skill "
            "and passes the task-agnostic unit tests.\n\n"
            "## Hand-off notes for the coder\n"
            f"Use the built-in program `{r.robot}/{r.skill}` unchanged.\n"
        )

    def _program_reply(self, user: str) -> str:
        r = self._record(user)
        source = load_program(r.robot, r.skill)
        return f"Built-in library program for {r.skill}.\n\n```python\n{source.rstrip()}\n```\n"

    _answer_coder = _program_reply
    _answer_modifier = _program_reply

    def _answer_diagnosis(self, user: str) -> str:
        return (
            "1. **Symptom**: the built-in program did not pass validation. **Cause**: the "
            "offline backend has no diagnosis model. **Fix**: regenerate with the anthropic "
            "backend, or report the failing built-in skill as a bug."
        )

    def _answer_unit_test_proposer(self, user: str) -> str:
        self._record(user)
        return f"```python\n{_OFFLINE_SKILL_TEST}```\n"

    def _answer_skill_proposer(self, user: str) -> str:
        robot = extract_tag(user, "robot") or ""
        count = int(extract_tag(user, "count") or "10")
        seen = {
            line.strip().split()[0].lower()
            for line in (extract_tag(user, "already_proposed") or "").splitlines()
            if line.strip() and line.strip() != "(none)"
        }
        out = []
        for r in library_records(robot):
            if r.skill.lower() in seen:
                continue
            category = BUILTIN_CATEGORIES.get((r.robot, r.skill))
            out.append(
                {
                    "name": r.skill,
                    "prompt": r.prompt,
                    "tag": r.tag,
                    "category": category,
                    "aerial": r.aerial,
                }
            )
            if len(out) >= count:
                break
        return "```json\n" + json.dumps(out, indent=1) + "\n```\n"
