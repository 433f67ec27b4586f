"""LLM clients: the one interface every agent call of MimicAgent goes through.

A *client* is an ``anthropic.Anthropic`` instance or any object with the same call
(DESIGN.md, "LLM harness")::

    response = client.messages.create(model=..., max_tokens=..., system=..., messages=[...])
    text = "".join(block.text for block in response.content)
    response.usage.input_tokens, response.usage.output_tokens

Tests replace it with a scripted fake; :func:`make_client` builds the two real backends:

``"anthropic"``
    The official SDK (imported lazily; ``pip install 'mimicagent[gen]'``), reading
    ``ANTHROPIC_API_KEY``, wrapped in :class:`RetryingClient` (exponential backoff with jitter
    on rate-limit, overload, server and connection errors).
``"offline"``
    :class:`OfflineClient`, which serves the built-in skill library
    (:mod:`reference_gen.library`) for the prompts it recognises and refuses every other prompt
    with :class:`OfflinePromptError`.

Token accounting across one run is :class:`TokenBudget`'s job.
"""

from __future__ import annotations

import json
import os
import random
import re
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

BACKENDS: tuple[str, ...] = ("anthropic", "offline")
"""Names accepted by :func:`make_client` and ``mimic generate --backend``."""

DEFAULT_MODEL = "claude-opus-5-5"
"""Default Anthropic model: the newest Opus in the installed SDK's model list (the family the
paper's harness gained most with); override with ``model=`` / ``--model`` or ``MIMIC_MODEL``."""

MODEL_ENV = "MIMIC_MODEL"
"""Environment variable that overrides :data:`DEFAULT_MODEL`."""

API_KEY_ENV = "ANTHROPIC_API_KEY"

OFFLINE_MODEL = "offline-library"
"""Model name the offline backend reports."""

RETRYABLE_STATUS: frozenset[int] = frozenset({408, 409, 429, 500, 502, 503, 504, 529})
"""HTTP statuses worth retrying: time-out, conflict, rate limit, server errors, overload."""

_RETRYABLE_NAMES: frozenset[str] = frozenset(
    {"APIConnectionError", "APITimeoutError", "RateLimitError", "OverloadedError"}
)


# --------------------------------------------------------------------------- errors


class MissingAPIKeyError(ValueError):
    """The anthropic backend was chosen but ``ANTHROPIC_API_KEY`` is not set."""


class MissingDependencyError(ImportError, ValueError):
    """An optional dependency (the ``anthropic`` SDK) is not installed.

    Also a ``ValueError`` so that the ``mimic`` CLI reports it as a one-line user error.
    """


class OfflinePromptError(LookupError):
    """The offline backend has no built-in program for this prompt."""


class TokenBudgetExceeded(RuntimeError):
    """A run has used up its token budget; the harness stops it with this reason."""


# --------------------------------------------------------------------------- response types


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


# --------------------------------------------------------------------------- token budget


class TokenBudget:
    """Counts the tokens of one run and refuses further calls once ``limit`` is reached.

    Thread-safe. ``limit=None`` means unlimited.

    Args:
        limit: total (input + output) tokens allowed, or None.
    """

    def __init__(self, limit: int | None = None) -> None:
        if limit is not None and limit <= 0:
            raise ValueError(f"token budget must be a positive number of tokens, got {limit}")
        self.limit = limit
        self.input_tokens = 0
        self.output_tokens = 0
        self.calls = 0
        self._lock = threading.Lock()

    @property
    def total(self) -> int:
        """Input plus output tokens used so far."""
        return self.input_tokens + self.output_tokens

    def check(self) -> None:
        """Raise :class:`TokenBudgetExceeded` when the budget is spent.

        Raises:
            TokenBudgetExceeded: ``total >= limit``.
        """
        with self._lock:
            if self.limit is not None and self.total >= self.limit:
                raise TokenBudgetExceeded(
                    f"token budget exhausted: {self.total:,} tokens used of {self.limit:,} "
                    f"allowed after {self.calls} call(s); raise it with token_budget= "
                    "(CLI: --token-budget) or simplify the prompt"
                )

    def add(self, input_tokens: int, output_tokens: int) -> None:
        """Record one call's usage."""
        with self._lock:
            self.input_tokens += int(input_tokens)
            self.output_tokens += int(output_tokens)
            self.calls += 1

    def to_dict(self) -> dict[str, int | None]:
        """``{"input", "output", "total", "calls", "limit"}``."""
        return {
            "input": self.input_tokens,
            "output": self.output_tokens,
            "total": self.total,
            "calls": self.calls,
            "limit": self.limit,
        }


# --------------------------------------------------------------------------- retries


@dataclass(frozen=True)
class RetryPolicy:
    """Exponential backoff with full jitter: ``delay_k = U(0, min(max_delay, base * 2**k))``.

    A ``retry-after`` header on the error response, when present, is honoured instead
    (capped at ``max_delay``).
    """

    max_retries: int = 6
    """Retries after the first try (7 tries in all by default)."""
    base_delay: float = 2.0
    """Backoff scale, s."""
    max_delay: float = 60.0
    """Longest wait between two tries, s."""


def is_retryable(exc: BaseException) -> bool:
    """True for rate-limit (429), overload (529), other 5xx, time-out and connection errors."""
    status = getattr(exc, "status_code", None)
    if isinstance(status, int):
        return status in RETRYABLE_STATUS
    return any(cls.__name__ in _RETRYABLE_NAMES for cls in type(exc).__mro__)


def _retry_after(exc: BaseException) -> float | None:
    response = getattr(exc, "response", None)
    headers = getattr(response, "headers", None)
    if headers is None:
        return None
    try:
        value = headers.get("retry-after")
        return float(value) if value is not None else None
    except (TypeError, ValueError, AttributeError):
        return None


def retry_delay(
    exc: BaseException, attempt: int, policy: RetryPolicy, rng: random.Random | None = None
) -> float:
    """Seconds to wait before retry number ``attempt`` (0-based) after ``exc``."""
    after = _retry_after(exc)
    if after is not None and after >= 0:
        return min(after, policy.max_delay)
    cap = min(policy.max_delay, policy.base_delay * (2.0**attempt))
    return (rng or random).uniform(0.0, cap)


class _RetryingMessages:
    def __init__(self, owner: RetryingClient) -> None:
        self._owner = owner

    def create(self, **kwargs: Any) -> Any:
        owner = self._owner
        attempt = 0
        while True:
            try:
                return owner.client.messages.create(**kwargs)
            except Exception as exc:
                if not is_retryable(exc) or attempt >= owner.policy.max_retries:
                    raise
                delay = retry_delay(exc, attempt, owner.policy, owner.rng)
                if owner.on_retry is not None:
                    owner.on_retry(exc, attempt + 1, delay)
                owner.sleep(delay)
                attempt += 1


class RetryingClient:
    """Wrap a client so ``messages.create`` retries transient API errors.

    Args:
        client: the wrapped client.
        policy: backoff settings.
        sleep: the wait function (injectable for tests).
        rng: jitter source.
        on_retry: called as ``on_retry(exc, retry_number, delay_s)`` before each wait.
    """

    def __init__(
        self,
        client: Any,
        policy: RetryPolicy | None = None,
        *,
        sleep: Callable[[float], None] = time.sleep,
        rng: random.Random | None = None,
        on_retry: Callable[[BaseException, int, float], None] | None = None,
    ) -> None:
        self.client = client
        self.policy = policy or RetryPolicy()
        self.sleep = sleep
        self.rng = rng
        self.on_retry = on_retry
        self.messages = _RetryingMessages(self)


# --------------------------------------------------------------------------- offline backend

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


def library_records(robot: str) -> list[Any]:
    """Every built-in library record of ``robot`` (objects with ``.robot``, ``.skill``,
    ``.prompt``)."""
    from reference_gen import library

    for name in ("list_skills", "list_records", "records", "skills"):
        fn = getattr(library, name, None)
        if callable(fn):
            try:
                out = list(fn(robot))
            except TypeError:
                out = [r for r in fn() if getattr(r, "robot", robot) == robot]
            return [r for r in out if hasattr(r, "skill")]
    for name in ("LIBRARY", "RECORDS", "SKILLS"):
        table = getattr(library, name, None)
        if table is not None:
            values = table.values() if isinstance(table, dict) else table
            return [r for r in values if getattr(r, "robot", None) == robot]
    return []


def match_library(prompt: str, robot: str) -> Any | None:
    """The built-in library record matching ``prompt`` on ``robot``, or None."""
    from reference_gen import library

    return library.match_prompt(prompt, robot)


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
            f"NAME: {r.skill}\n\n"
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
        from reference_gen import library

        source = library.load_program(r.robot, r.skill)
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
            tag = getattr(r, "tag", None) or _guess_tag(r.skill, r.prompt, robot)
            aerial = getattr(r, "aerial", None)
            if aerial is None:
                aerial = bool(re.search(r"flip|jump|hop|leap|aerial", r.prompt, re.I))
            out.append({"name": r.skill, "prompt": r.prompt, "tag": tag, "aerial": bool(aerial)})
            if len(out) >= count:
                break
        return "```json\n" + json.dumps(out, indent=1) + "\n```\n"


def _guess_tag(skill: str, prompt: str, robot: str) -> str:
    if robot != "go2w":
        return "Passive limb-driven"
    text = f"{skill} {prompt}".lower()
    wheels = bool(re.search(r"\bwheels?\b|\broll|skate|glide|\bdriv|drift", text))
    legs = bool(re.search(r"step|walk|flip|jump|hop|trot|handstand|leg|gallop|bound", text))
    if wheels and legs:
        return "Hybrid"
    return "Active wheel-driven" if wheels else "Passive limb-driven"


# --------------------------------------------------------------------------- factory


def resolve_model(backend: str, model: str | None = None) -> str:
    """The model a run uses: ``model``, else ``$MIMIC_MODEL``, else :data:`DEFAULT_MODEL`."""
    if backend == "offline":
        return model or OFFLINE_MODEL
    return model or os.environ.get(MODEL_ENV) or DEFAULT_MODEL


def check_backend(backend: str) -> str:
    """Validate a backend name.

    Raises:
        ValueError: unknown backend; the message lists the valid ones.
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown LLM backend {backend!r}; choose one of {', '.join(BACKENDS)}")
    return backend


def make_client(
    backend: str = "anthropic",
    model: str | None = None,
    *,
    retry: RetryPolicy | None = None,
    timeout_s: float = 600.0,
) -> Any:
    """Build the client of a backend.

    Args:
        backend: ``"anthropic"`` or ``"offline"``.
        model: unused by the client itself (models are passed per request); accepted so that
            callers can build a client and resolve a model in one place.
        retry: backoff settings of the anthropic client.
        timeout_s: per-request time-out of the anthropic client, seconds.

    Returns:
        A client with ``messages.create(...)``.

    Raises:
        ValueError: unknown backend.
        MissingAPIKeyError: ``ANTHROPIC_API_KEY`` is not set (anthropic backend).
        MissingDependencyError: the ``anthropic`` package is not installed.
    """
    check_backend(backend)
    if backend == "offline":
        return OfflineClient()
    if not os.environ.get(API_KEY_ENV):
        raise MissingAPIKeyError(
            f"{API_KEY_ENV} is not set: the anthropic backend needs an API key; set "
            f"{API_KEY_ENV} (export {API_KEY_ENV}=sk-ant-...) or use --backend offline for the "
            "built-in skills"
        )
    try:
        import anthropic
    except ImportError:
        raise MissingDependencyError(
            "the anthropic backend needs the 'anthropic' package; install it with "
            "pip install 'mimicagent[gen]' (or use --backend offline)"
        ) from None
    # Retries live in RetryingClient (one place, testable); the SDK's own are switched off.
    sdk = anthropic.Anthropic(max_retries=0, timeout=timeout_s)
    return RetryingClient(sdk, retry)
