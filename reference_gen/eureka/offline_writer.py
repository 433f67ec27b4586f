"""The offline reward writer: serves the hand-written rewards with small scripted variations.

:class:`OfflineRewardWriter` has the ``messages.create`` call of an LLM client and answers
only ``ROLE: reward_writer`` requests. It is no LLM and says so in every reply: it returns the
built-in hand-written reward program of the requested skill
(:func:`reference_gen.eureka.human_rewards.human_reward`), unchanged for the first sample and,
for later samples, with one weight constant (``W_...``) scaled by a scripted factor, so that a
search has distinct candidates to train and rank. It ignores the reflection. Skills without a
hand-written reward are refused with :class:`~reference_gen.agents.llm.OfflinePromptError`. Token
usage is reported as zero.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from typing import Any

from reference_gen.agents.llm_types import Message, text_message
from reference_gen.agents.offline_client import OfflinePromptError, extract_tag
from reference_gen.eureka.human_rewards import human_reward

__all__ = ["FACTORS", "OFFLINE_WRITER_MODEL", "OfflineRewardWriter", "vary_weights"]

OFFLINE_WRITER_MODEL = "offline-human-rewards"
FACTORS: tuple[float, ...] = (0.5, 2.0, 0.25, 4.0)
"""Scripted weight factors of the variations, in order."""

_WEIGHT = re.compile(r"^(W_[A-Z0-9_]+) = ([0-9.eE+-]+)[ \t]*$", re.M)


def vary_weights(source: str, variation: int) -> tuple[str, str]:
    """``source`` with variation number ``variation`` applied, and a description of it.

    Variation 0 is the program unchanged; variation k >= 1 multiplies weight constant number
    (k - 1) mod W (in file order) by ``FACTORS[((k - 1) // W) mod len(FACTORS)]``.
    """
    weights = list(_WEIGHT.finditer(source))
    if variation == 0 or not weights:
        return source, "unchanged"
    k = variation - 1
    match = weights[k % len(weights)]
    factor = FACTORS[(k // len(weights)) % len(FACTORS)]
    name, value = match.group(1), float(match.group(2))
    line = f"{name} = {value * factor:.6g}  # offline variation: x{factor:g}"
    varied = source[: match.start()] + line + source[match.end() :]
    return varied, f"{name} x{factor:g}"


def _user_texts(messages: Sequence[dict[str, Any]]) -> str:
    parts = []
    for msg in messages:
        if msg.get("role") == "user":
            content = msg.get("content")
            if isinstance(content, str):
                parts.append(content)
            else:
                parts += [b.get("text", "") for b in content or [] if isinstance(b, dict)]
    return "\n".join(parts)


class _Messages:
    def __init__(self, owner: OfflineRewardWriter) -> None:
        self._owner = owner

    def create(
        self,
        *,
        model: str = OFFLINE_WRITER_MODEL,
        max_tokens: int = 0,
        system: Any = "",
        messages: Sequence[dict[str, Any]] = (),
        **_: Any,
    ) -> Message:
        text = system if isinstance(system, str) else str(system)
        if not text.lstrip().startswith("ROLE: reward_writer"):
            raise ValueError(
                "the offline reward writer answers only 'ROLE: reward_writer' requests; use "
                "the offline backend of reference_gen.agents.llm for the other agents"
            )
        return text_message(self._owner.answer(_user_texts(messages)), model=OFFLINE_WRITER_MODEL)


class OfflineRewardWriter:
    """A reward-writer client that serves the hand-written rewards; see the module docstring."""

    model = OFFLINE_WRITER_MODEL

    def __init__(self) -> None:
        self.messages = _Messages(self)
        self._served: dict[tuple[str, str], int] = {}

    def answer(self, user: str) -> str:
        """The reply to a request whose user messages are ``user``."""
        robot = extract_tag(user, "robot") or ""
        skill = extract_tag(user, "skill") or ""
        try:
            source = human_reward(robot, skill)
        except ValueError as exc:
            raise OfflinePromptError(
                f"the offline reward writer has no hand-written reward for {skill or '?'} on "
                f"{robot or '?'} ({exc}); set ANTHROPIC_API_KEY and use --backend anthropic"
            ) from None
        key = (robot, skill)
        variation = self._served.get(key, 0)
        self._served[key] = variation + 1
        varied, what = vary_weights(source, variation)
        return (
            f"Offline reward writer (no LLM): the built-in hand-written reward for {skill} on "
            f"{robot}, scripted variation {variation} ({what}); the reflection is not read.\n\n"
            f"```python\n{varied.rstrip()}\n```\n"
        )
