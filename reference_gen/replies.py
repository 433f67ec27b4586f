"""Parsing the agents' replies: code blocks, the plan's skill name, skill proposals.

Replies are parsed strictly: a reply without exactly one ```python block raises
:class:`ReplyFormatError`, whose message is fed back to the agents like a failed unit test.
The request side (system prompts, user messages) is :mod:`reference_gen.agents`, which
re-exports every name of this module.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from typing import Any

from mimic_envs.references import SKILL_NAME  # one rule for skill names

TAXONOMY: dict[str, tuple[str, ...]] = {
    "go2w": ("Active wheel-driven", "Passive limb-driven", "Hybrid"),
    "go2": ("Passive limb-driven",),
}
"""Skill taxonomy tags per robot (paper, "Automatic Skill Generation")."""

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


@dataclass(frozen=True)
class Plan:
    """The planner's reply and the skill name it proposed (``NAME:`` line), if any."""

    text: str
    name: str | None


# --------------------------------------------------------------------------- reply parsing

_FENCE = re.compile(r"^[ \t]*```[ \t]*([A-Za-z0-9_+-]*)[^\n]*\n(.*?)^[ \t]*```[ \t]*$", re.M | re.S)
_OPEN_FENCE = re.compile(r"^[ \t]*```[ \t]*([A-Za-z0-9_+-]*)", re.M)


def code_blocks(text: str) -> list[tuple[str, str]]:
    """Every closed fenced block of ``text`` as (language tag lower-cased, body)."""
    return [(m.group(1).lower(), m.group(2)) for m in _FENCE.finditer(text)]


def _extract_block(text: str, langs: tuple[str, ...], label: str) -> str:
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
    opened = [m.group(1).lower() for m in _OPEN_FENCE.finditer(text)]
    if any(lang in langs for lang in opened):
        raise ReplyFormatError(
            f"the ```{label} block in the reply is not closed with ``` (the reply may have been "
            f"cut off); reply with one complete, closed ```{label} block and keep it shorter"
        )
    other = [lang or "untagged" for lang, _ in blocks]
    found = f" (found only {', '.join(other)} block(s))" if other else ""
    raise ReplyFormatError(
        f"the reply contains no ```{label} code block{found}; reply with exactly one fenced "
        f"block that starts with ```{label} on its own line and ends with ```"
    )


def extract_python(text: str) -> str:
    """The body of the reply's single ```python block.

    Raises:
        ReplyFormatError: no block, several blocks, an empty or an unclosed block.
    """
    return _extract_block(text, ("python", "py", "python3"), "python")


def extract_json(text: str) -> Any:
    """The parsed content of the reply's single ```json block.

    Raises:
        ReplyFormatError: no block, several blocks, or invalid JSON.
    """
    body = _extract_block(text, ("json",), "json")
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


def name_from_prompt(prompt: str, max_words: int = 3) -> str:
    """Deterministic fallback skill name from a prompt's content words.

    >>> name_from_prompt("the wheeled quadruped performs a full forward flip and lands upright")
    'ForwardFlipLands'
    """
    words = [w for w in re.findall(r"[A-Za-z][A-Za-z0-9]*", prompt) if w.lower() not in _STOPWORDS]
    name = "".join(w.capitalize() for w in words[:max_words])
    return name or "Skill"


def parse_plan(text: str) -> Plan:
    """Split the planner's reply into the plan and its proposed name (None when missing)."""
    m = _NAME_LINE.search(text)
    name = camel_case(m.group(1)) if m else None
    return Plan(text.strip(), name)


@dataclass(frozen=True)
class Proposal:
    """One proposed skill."""

    name: str
    prompt: str
    tag: str
    aerial: bool

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "prompt": self.prompt, "tag": self.tag, "aerial": self.aerial}


def parse_proposals(text: str, robot: str) -> tuple[list[Proposal], list[str]]:
    """The proposals of a skill-proposer reply and the problems with skipped entries.

    Raises:
        ReplyFormatError: no single ```json block, or its content is not a list.
    """
    data = extract_json(text)
    if isinstance(data, dict):
        data = data.get("skills", data.get("proposals", data))
    if not isinstance(data, list):
        raise ReplyFormatError("the ```json block must hold a JSON array of skill objects")
    tags = TAXONOMY.get(robot, TAXONOMY["go2w"])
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
        tag = _match_tag(str(item.get("tag", "")), tags)
        aerial = item.get("aerial", False)
        out.append(Proposal(name, prompt, tag, aerial is True or str(aerial).lower() == "true"))
    return out, problems


def _match_tag(tag: str, tags: tuple[str, ...]) -> str:
    """Map a free-form tag onto the robot's taxonomy (the first tag when nothing fits)."""
    low = tag.strip().lower()
    for t in tags:
        if low == t.lower():
            return t
    for key, t in (
        ("hybrid", "Hybrid"),
        ("wheel", "Active wheel-driven"),
        ("active", "Active wheel-driven"),
        ("limb", "Passive limb-driven"),
        ("passive", "Passive limb-driven"),
    ):
        if key in low and t in tags:
            return t
    return tags[0]
