"""Parsing the agents' replies: code blocks, the plan's name and aerial flag, skill proposals.

Replies are parsed strictly: a reply without exactly one ```python block raises
:class:`ReplyFormatError`, whose message is fed back to the agents like a failed unit test.
The request side (system prompts, user messages) is :mod:`reference_gen.agents.requests`, which
re-exports every name of this module.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from typing import Any

from mimic_envs.references import SKILL_NAME  # one rule for skill names
from reference_gen.library.taxonomy import REGIMES, match_category, match_regime

TAXONOMY: dict[str, tuple[str, ...]] = REGIMES
"""Skill taxonomy tags (motion regimes) per robot (paper, "Automatic Skill Generation")."""

_STOPWORDS = frozenset(
    """a an the and or but of to in on at by for with from into onto over under up down its it
    is are be being was were this that then than as while so very robot robots quadruped
    wheeled legged dog go2 go2w go2-w unitree performs perform performing does do doing make
    makes let lets should will can which who whose using use uses all four its own itself
    one two three times time slowly quickly smoothly gently briefly full fully back""".split()  # noqa: SIM905
)


class ReplyFormatError(ValueError):
    """An agent's reply does not have the required shape (e.g. no ```python block).

    The message is written for the LLM: it is fed back as the failure of the attempt.
    """

    kind = "reply_format"


class UnclosedBlockError(ReplyFormatError):
    """The reply opens a code block that it never closes; ``body`` is what follows the fence.

    ``complete`` says whether the model ended its turn normally (``stop_reason`` ``end_turn``
    or ``stop_sequence``): then the reply was not cut off, only the closing fence is missing.
    """

    def __init__(self, message: str, body: str, complete: bool | None) -> None:
        super().__init__(message)
        self.body = body
        self.complete = complete


@dataclass(frozen=True)
class Plan:
    """The planner's reply, the skill name it proposed (``NAME:`` line) and whether it plans
    flight phases (``AERIAL:`` line, else its sub-phase table; None when it says neither)."""

    text: str
    name: str | None
    aerial: bool | None = None


# --------------------------------------------------------------------------- reply parsing

_FENCE = re.compile(r"^[ \t]*```[ \t]*([A-Za-z0-9_+-]*)[^\n]*\n(.*?)^[ \t]*```[ \t]*$", re.M | re.S)
_OPEN_FENCE = re.compile(r"^[ \t]*```[ \t]*([A-Za-z0-9_+-]*)", re.M)


def code_blocks(text: str) -> list[tuple[str, str]]:
    """Every closed fenced block of ``text`` as (language tag lower-cased, body)."""
    return [(m.group(1).lower(), m.group(2)) for m in _FENCE.finditer(text)]


_COMPLETE_STOPS = frozenset({"end_turn", "stop_sequence"})


def _extract_block(
    text: str, langs: tuple[str, ...], label: str, stop_reason: str | None = None
) -> str:
    if not text.strip():
        why = f" (stop_reason {stop_reason!r})" if stop_reason else ""
        raise ReplyFormatError(
            f"the reply is empty{why}: it holds no text at all; reply with exactly one "
            f"```{label} block"
        )
    blocks = code_blocks(text)
    wanted = [body for lang, body in blocks if lang in langs]
    if len(wanted) == 1:
        body = wanted[0].strip("\n")
        if not body.strip():
            raise ReplyFormatError(
                f"the ```{label} block in the reply is empty; put the code in it"
            )
        return body + "\n"
    if len(wanted) > 1:
        raise ReplyFormatError(
            f"the reply contains {len(wanted)} ```{label} blocks; reply with exactly one "
            f"```{label} block holding the complete {'program' if label == 'python' else 'answer'}"
        )
    opened = [m for m in _OPEN_FENCE.finditer(text) if m.group(1).lower() in langs]
    if opened:
        last = opened[-1]
        body = text[last.end() :].split("\n", 1)[1] if "\n" in text[last.end() :] else ""
        complete = None if stop_reason is None else stop_reason in _COMPLETE_STOPS
        if complete:
            why = (
                f"the ```{label} block in the reply is not closed with ```; the reply itself is "
                f"complete (the model ended its turn, stop_reason {stop_reason!r}; it was not "
                "cut off), so only the closing fence is missing: end the block with ``` on its "
                "own line"
            )
        elif stop_reason == "max_tokens":
            why = (
                f"the ```{label} block in the reply is not closed with ```: the reply was cut "
                "off at the max_tokens limit (stop_reason 'max_tokens'), so the "
                f"{'code' if label == 'python' else 'answer'} is incomplete; reply with one "
                f"complete, closed ```{label} block and keep it shorter"
            )
        else:
            why = (
                f"the ```{label} block in the reply is not closed with ``` (the reply may have "
                f"been cut off); reply with one complete, closed ```{label} block and keep it "
                "shorter"
            )
        raise UnclosedBlockError(why, body.rstrip() + "\n" if body.strip() else "", complete)
    other = [lang or "untagged" for lang, _ in blocks]
    found = f" (found only {', '.join(other)} block(s))" if other else ""
    raise ReplyFormatError(
        f"the reply contains no ```{label} code block{found}; reply with exactly one fenced "
        f"block that starts with ```{label} on its own line and ends with ```"
    )


def extract_python(text: str, stop_reason: str | None = None) -> str:
    """The body of the reply's single ```python block.

    Args:
        text: the reply.
        stop_reason: the response's ``stop_reason`` when known; it tells an unclosed block in
            a complete reply (``end_turn``) from one cut off at ``max_tokens``.

    Raises:
        UnclosedBlockError: the block is opened but never closed (its ``body`` holds the code).
        ReplyFormatError: no block, several blocks or an empty block.
    """
    return _extract_block(text, ("python", "py", "python3"), "python", stop_reason)


def extract_json(text: str, stop_reason: str | None = None) -> Any:
    """The parsed content of the reply's single ```json block.

    Args:
        text: the reply.
        stop_reason: the response's ``stop_reason`` when known (an unclosed block cut off at
            ``max_tokens`` is then reported as such).

    Raises:
        UnclosedBlockError: the block is opened but never closed.
        ReplyFormatError: empty reply, no block, several blocks, or invalid JSON.
    """
    body = _extract_block(text, ("json",), "json", stop_reason)
    try:
        return json.loads(body)
    except json.JSONDecodeError as exc:
        raise ReplyFormatError(f"the ```json block is not valid JSON: {exc}") from None


_NAME_LINE = re.compile(r"^[ \t>#*_`]*NAME[*_`]*[ \t]*:[ \t]*(.+)$", re.M | re.I)


def camel_case(text: str, max_len: int = 40) -> str | None:
    """A CamelCase skill name from free text (``"front flip"`` -> ``"FrontFlip"``), or None."""
    text = text.strip().strip("*_`'\".")
    if SKILL_NAME.match(text) and len(text) <= max_len:
        return text
    words = re.findall(r"[A-Za-z0-9]+", text)
    if not words:
        return None
    name = "".join(w[:1].upper() + w[1:] if not w.isupper() else w.capitalize() for w in words)
    if not name[0].isalpha():
        name = "Skill" + name
    return name[:max_len] if SKILL_NAME.match(name[:max_len]) else None


_CLAUSE_BREAK = re.compile(r"[,.;:!?()]|\b(?:and|then|while|before|after|until|but)\b", re.I)
_NOT_ADVERBS = frozenset({"belly", "fly", "wobbly", "wiggly", "rally"})


def _content_words(text: str) -> list[str]:
    words = re.findall(r"[A-Za-z][A-Za-z0-9]*", text)
    return [
        w
        for w in words
        if w.lower() not in _STOPWORDS
        and not (w.lower().endswith("ly") and len(w) > 4 and w.lower() not in _NOT_ADVERBS)
    ]


def name_from_prompt(prompt: str, max_words: int = 3) -> str:
    """Deterministic fallback skill name: the content words of the prompt's first clause.

    Articles, the robot's name, filler verbs and adverbs are left out, and the name stops at
    the first ``and`` / ``then`` / comma, so it names the skill rather than the sentence.

    >>> name_from_prompt("the wheeled quadruped performs a full forward flip and lands upright")
    'ForwardFlip'
    """
    words: list[str] = []
    for clause in _CLAUSE_BREAK.split(prompt):
        words = _content_words(clause)
        if words:
            break
    name = "".join(w.capitalize() for w in words[:max_words])
    return name or "Skill"


_AERIAL_LINE = re.compile(r"\bAERIAL[*_`]*[ \t]*[:=][ \t*_`]*((?i:true|false|yes|no))\b")
_LEG_COLUMNS = ("fl", "fr", "rl", "rr")
_AIRBORNE = re.compile(r"\b(air|airborne|flight|flying|swing|tuck(ed)?|lifted)\b")
_GROUNDED = re.compile(r"\b(stance|contact|ground|grounded|planted|roll(ing)?|support|down)\b")


def _cells(line: str) -> list[str]:
    return [c.strip().strip("*_`").strip().lower() for c in line.strip().strip("|").split("|")]


def plan_flight_phases(text: str) -> bool | None:
    """Whether the plan's sub-phase table has a row with all four legs in the air.

    Reads the first Markdown table whose header has FL, FR, RL and RR columns; None when the
    plan has no such table.
    """
    lines = text.splitlines()
    for i, line in enumerate(lines):
        if not line.lstrip().startswith("|"):
            continue
        header = _cells(line)
        if not all(leg in header for leg in _LEG_COLUMNS):
            continue
        cols = [header.index(leg) for leg in _LEG_COLUMNS]
        rows = 0
        for row_line in lines[i + 1 :]:
            if not row_line.lstrip().startswith("|"):
                break
            row = _cells(row_line)
            if len(row) <= max(cols) or set("".join(row)) <= set("-: "):
                continue  # the separator row, or a short row
            rows += 1
            legs = [row[c] for c in cols]
            if all(_AIRBORNE.search(c) and not _GROUNDED.search(c) for c in legs):
                return True
        if rows:
            return False
    return None


def plan_aerial(text: str) -> bool | None:
    """The plan's ``AERIAL: yes|no`` line, else :func:`plan_flight_phases`; None if neither."""
    m = _AERIAL_LINE.search(text)
    if m:
        return m.group(1).lower() in ("true", "yes")
    return plan_flight_phases(text)


def parse_plan(text: str) -> Plan:
    """Split the planner's reply into the plan, its proposed name and its aerial flag."""
    m = _NAME_LINE.search(text)
    name = camel_case(m.group(1)) if m else None
    return Plan(text.strip(), name, plan_aerial(text))


def reply_name(text: str) -> str | None:
    """The CamelCase skill name of a reply's ``NAME:`` line (outside code blocks), or None."""
    m = _NAME_LINE.search(_FENCE.sub("", text))
    return camel_case(m.group(1)) if m else None


def mark_cut_off(text: str, stop_reason: str | None, what: str) -> str:
    """``text`` with a note appended when the reply was cut off at ``max_tokens``.

    For replies used as prose (a plan, a diagnosis): the agents that read them then know the
    end is missing. ``what`` names the reply (``"plan"``, ``"diagnosis"``).
    """
    if stop_reason != "max_tokens":
        return text
    return (
        f"{text.rstrip()}\n\n(Note: this {what} was cut off at the max_tokens limit "
        "(stop_reason 'max_tokens'); its last part is missing.)"
    )


_REVISED_PLAN = re.compile(r"<revised_plan>\s*(.*?)\s*</revised_plan>", re.S | re.I)


def split_revised_plan(text: str) -> tuple[str | None, str]:
    """``(revised plan or None, the reply without it)`` of a modifier reply.

    A modifier that changes the motion returns the complete revised plan between
    ``<revised_plan>`` tags; the rest of the reply holds the program.
    """
    m = _REVISED_PLAN.search(text)
    if m is None or not m.group(1).strip():
        return None, text
    return m.group(1).strip(), text[: m.start()] + text[m.end() :]


@dataclass(frozen=True)
class Proposal:
    """One proposed skill: its regime (``tag``), its category and the aerial flag."""

    name: str
    prompt: str
    tag: str
    """The motion regime (:data:`reference_gen.library.taxonomy.REGIMES`)."""
    aerial: bool
    category: str | None = None
    """One of :data:`reference_gen.library.taxonomy.CATEGORIES`; None when the reply gave none."""

    @property
    def regime(self) -> str:
        """The motion regime (the same as ``tag``)."""
        return self.tag

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "prompt": self.prompt,
            "tag": self.tag,
            "category": self.category,
            "aerial": self.aerial,
        }


def parse_proposals(
    text: str, robot: str, stop_reason: str | None = None
) -> tuple[list[Proposal], list[str]]:
    """The proposals of a skill-proposer reply and the problems with their entries.

    An entry without a usable name or prompt is skipped; one whose category is not one of the
    six is kept with ``category=None`` and a problem noted. ``stop_reason`` is the response's
    (see :func:`extract_json`).

    Raises:
        ReplyFormatError: no single ```json block, or its content is not a list.
    """
    data = extract_json(text, stop_reason)
    if isinstance(data, dict):
        data = data.get("skills", data.get("proposals", data))
    if not isinstance(data, list):
        raise ReplyFormatError("the ```json block must hold a JSON array of skill objects")
    out: list[Proposal] = []
    problems: list[str] = []
    for i, item in enumerate(data):
        if not isinstance(item, dict):
            problems.append(f"entry {i} is not an object")
            continue
        name = camel_case(str(item.get("name", "")))
        prompt = str(item.get("prompt", "")).strip()
        if not name or not prompt:
            problems.append(f"entry {i} lacks a usable name or prompt")
            continue
        tag = match_regime(str(item.get("tag", item.get("regime", ""))), robot)
        raw_category = str(item.get("category", "") or "")
        category = match_category(raw_category)
        if category is None:
            why = (
                f"category {raw_category!r} is not one of the six"
                if raw_category
                else "no category"
            )
            problems.append(f"{name}: {why}; counted as uncategorised")
        aerial = item.get("aerial", False)
        out.append(
            Proposal(name, prompt, tag, aerial is True or str(aerial).lower() == "true", category)
        )
    return out, problems
