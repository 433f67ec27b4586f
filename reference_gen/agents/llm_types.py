"""Response types shared by every LLM client (the anthropic SDK, the offline backend, fakes).

A response has the SDK's shape: ``response.content`` (text blocks) and ``response.usage``
(``input_tokens`` / ``output_tokens``). :func:`response_text` and :func:`response_usage` read
any such object; :class:`Message` and :func:`text_message` build one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol


class LLMClient(Protocol):
    """Anything with ``messages.create(model=, max_tokens=, system=, messages=)``."""

    messages: Any


@dataclass(frozen=True)
class TextBlock:
    """One text block of a response (the shape of the SDK's ``TextBlock``)."""

    text: str
    type: str = "text"


@dataclass(frozen=True)
class Usage:
    """Token usage of one response."""

    input_tokens: int = 0
    output_tokens: int = 0


@dataclass(frozen=True)
class Message:
    """A minimal response object with the SDK's ``content`` / ``usage`` attributes."""

    content: list[TextBlock]
    usage: Usage = field(default_factory=Usage)
    model: str = ""
    stop_reason: str = "end_turn"


def text_message(
    text: str, input_tokens: int = 0, output_tokens: int = 0, model: str = ""
) -> Message:
    """A :class:`Message` holding one text block (used by fakes and the offline backend)."""
    return Message([TextBlock(text)], Usage(input_tokens, output_tokens), model)


def response_text(response: Any) -> str:
    """Concatenate the text blocks of a response (non-text blocks are skipped)."""
    parts = []
    for block in getattr(response, "content", None) or []:
        text = getattr(block, "text", None)
        if isinstance(text, str) and getattr(block, "type", "text") == "text":
            parts.append(text)
    return "".join(parts)


def response_usage(response: Any) -> tuple[int, int]:
    """``(input_tokens, output_tokens)`` of a response; zeros when it reports none."""
    usage = getattr(response, "usage", None)
    if usage is None:
        return 0, 0

    def count(name: str) -> int:
        value = getattr(usage, name, 0)
        return int(value) if isinstance(value, (int, float)) and value > 0 else 0

    return count("input_tokens"), count("output_tokens")
