"""LLM clients: the one interface every agent call of MimicAgent goes through.

A *client* is an ``anthropic.Anthropic`` instance or any object with the same call
(docs/design.md, "LLM harness")::

    response = client.messages.create(model=..., max_tokens=..., system=..., messages=[...])
    text = "".join(block.text for block in response.content)
    response.usage.input_tokens, response.usage.output_tokens

Tests replace it with a scripted fake; :func:`make_client` builds the two real backends:

``"anthropic"``
    The official SDK (imported lazily; ``pip install 'mimicagent[gen]'``), with the
    credentials it resolves itself (``ANTHROPIC_API_KEY``, ``ANTHROPIC_AUTH_TOKEN`` or an SDK
    credentials profile), wrapped in :class:`RetryingClient` (exponential backoff with jitter
    on rate-limit, overload, server and connection errors; each retry can be announced with
    ``on_retry``, see :func:`retry_printer` and :func:`notify_retries`).
``"offline"``
    :class:`~reference_gen.agents.offline_client.OfflineClient`, which serves the built-in skill
    library (:mod:`reference_gen.library`) for the prompts it recognises and refuses every
    other prompt with :class:`~reference_gen.agents.offline_client.OfflinePromptError`.

The response types (:class:`Message`, :func:`text_message`, :func:`response_text`, ...) are in
:mod:`reference_gen.agents.llm_types`; both modules' names are re-exported here.

Token accounting across one run is :class:`TokenBudget`'s job.
"""

from __future__ import annotations

import contextlib
import os
import random
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextvars import ContextVar
from dataclasses import dataclass
from typing import Any, TextIO

# The offline backend and the response types live in their own modules; their names stay
# importable from here (``from reference_gen.agents.llm import OfflineClient, text_message``).
from reference_gen.agents.llm_types import (
    LLMClient,
    Message,
    TextBlock,
    Usage,
    response_text,
    response_usage,
    text_message,
)
from reference_gen.agents.offline_client import (
    OFFLINE_MODEL,
    OfflineClient,
    OfflinePromptError,
    extract_tag,
    library_records,
    match_library,
    offline_prompt_error,
)

__all__ = [
    "API_KEY_ENV",
    "BACKENDS",
    "DEFAULT_MODEL",
    "MODEL_ENV",
    "OFFLINE_MODEL",
    "RETRYABLE_STATUS",
    "LLMClient",
    "Message",
    "MissingAPIKeyError",
    "MissingDependencyError",
    "OfflineClient",
    "OfflinePromptError",
    "OnRetry",
    "RetryPolicy",
    "RetryingClient",
    "TextBlock",
    "TokenBudget",
    "TokenBudgetExceeded",
    "Usage",
    "calling",
    "check_backend",
    "current_call",
    "extract_tag",
    "is_retryable",
    "library_records",
    "make_client",
    "match_library",
    "notify_retries",
    "offline_prompt_error",
    "resolve_model",
    "response_text",
    "response_usage",
    "retry_delay",
    "retry_printer",
    "text_message",
]

BACKENDS: tuple[str, ...] = ("anthropic", "offline")
"""Names accepted by :func:`make_client` and ``mimic generate --backend``."""

DEFAULT_MODEL = "claude-opus-5-5"
"""Default Anthropic model: the newest Opus in the installed SDK's model list (the family the
paper's harness gained most with); override with ``model=`` / ``--model`` or ``MIMIC_MODEL``."""

MODEL_ENV = "MIMIC_MODEL"
"""Environment variable that overrides :data:`DEFAULT_MODEL`."""

API_KEY_ENV = "ANTHROPIC_API_KEY"

RETRYABLE_STATUS: frozenset[int] = frozenset({408, 409, 429, 500, 502, 503, 504, 529})
"""HTTP statuses worth retrying: time-out, conflict, rate limit, server errors, overload."""

_RETRYABLE_NAMES: frozenset[str] = frozenset(
    {"APIConnectionError", "APITimeoutError", "RateLimitError", "OverloadedError"}
)


# --------------------------------------------------------------------------- errors


class MissingAPIKeyError(ValueError):
    """The anthropic backend was chosen but the SDK found no credentials (no
    ``ANTHROPIC_API_KEY``, ``ANTHROPIC_AUTH_TOKEN`` or credentials profile)."""


class MissingDependencyError(ImportError, ValueError):
    """An optional dependency (the ``anthropic`` SDK) is not installed.

    Also a ``ValueError`` so that the ``mimic`` CLI reports it as a one-line user error.
    """


class TokenBudgetExceeded(RuntimeError):
    """A run has used up its token budget; the harness stops it with this reason."""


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
    (capped at ``max_delay``). No retry after the first starts once ``max_elapsed_s`` have
    passed since the first try (a wait that would end later is not begun; the first retry
    always runs, so a first try that hit the request time-out is tried again), so one request
    gives up after at most ``max_elapsed_s`` plus one request time-out. With the defaults, fast
    failures (429, 529) are retried 6 times within at most 2 + 4 + 8 + 16 + 32 + 60 = 122 s of
    waiting, or 6 x 60 = 360 s when the server asks for it (``retry-after``).
    """

    max_retries: int = 6
    """Retries after the first try (7 tries in all by default)."""
    base_delay: float = 2.0
    """Backoff scale, s."""
    max_delay: float = 60.0
    """Longest wait between two tries, s."""
    max_elapsed_s: float = 600.0
    """No retry begins later than this many seconds after the first try."""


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


OnRetry = Callable[[BaseException, int, float], None]
"""``on_retry(exc, retry_number, delay_s)``: called before each wait of :class:`RetryingClient`."""

_CALL_LABEL: ContextVar[str | None] = ContextVar("mimic_llm_call", default=None)
_RETRY_NOTIFIER: ContextVar[OnRetry | None] = ContextVar("mimic_llm_on_retry", default=None)


@contextlib.contextmanager
def calling(label: str) -> Iterator[None]:
    """Name the LLM call made inside the block (e.g. its agent role) for retry messages."""
    token = _CALL_LABEL.set(label)
    try:
        yield
    finally:
        _CALL_LABEL.reset(token)


def current_call() -> str | None:
    """The label of the enclosing :func:`calling` block, or None."""
    return _CALL_LABEL.get()


@contextlib.contextmanager
def notify_retries(on_retry: OnRetry | None) -> Iterator[None]:
    """Make :func:`make_client` give ``on_retry`` to the clients it builds inside the block
    (when the caller passes none), so that a command's code paths need not thread it."""
    token = _RETRY_NOTIFIER.set(on_retry)
    try:
        yield
    finally:
        _RETRY_NOTIFIER.reset(token)


def _status_label(exc: BaseException) -> str:
    status = getattr(exc, "status_code", None)
    name = type(exc).__name__
    return f"{status} {name}" if isinstance(status, int) else name


def retry_printer(stream: TextIO | None = None, policy: RetryPolicy | None = None) -> OnRetry:
    """An ``on_retry`` that prints one line per retry on ``stream`` (default stderr)::

    LLM coder call: 529 OverloadedError; retry 2/6 in 3.4 s
    """
    max_retries = (policy or RetryPolicy()).max_retries

    def on_retry(exc: BaseException, retry: int, delay: float) -> None:
        label = current_call() or "API"
        print(
            f"LLM {label} call: {_status_label(exc)}; retry {retry}/{max_retries} in {delay:.1f} s",
            file=stream or sys.stderr,
            flush=True,
        )

    return on_retry


class _RetryingMessages:
    def __init__(self, owner: RetryingClient) -> None:
        self._owner = owner

    def create(self, **kwargs: Any) -> Any:
        owner = self._owner
        policy = owner.policy
        attempt = 0
        start = owner.clock()
        while True:
            try:
                return owner.client.messages.create(**kwargs)
            except Exception as exc:
                if not is_retryable(exc):
                    raise
                elapsed = owner.clock() - start
                delay = retry_delay(exc, attempt, policy, owner.rng)
                # a first try that ran into the request time-out is still retried once
                late = attempt > 0 and elapsed + delay > policy.max_elapsed_s
                if attempt >= policy.max_retries or late:
                    exc.add_note(f"gave up after {attempt + 1} tries in {elapsed:.0f} s")
                    raise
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
        clock: monotonic seconds (injectable for tests), for ``policy.max_elapsed_s``.
    """

    def __init__(
        self,
        client: Any,
        policy: RetryPolicy | None = None,
        *,
        sleep: Callable[[float], None] = time.sleep,
        rng: random.Random | None = None,
        on_retry: OnRetry | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.client = client
        self.policy = policy or RetryPolicy()
        self.sleep = sleep
        self.rng = rng
        self.on_retry = on_retry
        self.clock = clock
        self.messages = _RetryingMessages(self)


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
    on_retry: OnRetry | None = None,
) -> Any:
    """Build the client of a backend.

    Args:
        backend: ``"anthropic"`` or ``"offline"``.
        model: unused by the client itself (models are passed per request); accepted so that
            callers can build a client and resolve a model in one place.
        retry: backoff settings of the anthropic client.
        timeout_s: per-request time-out of the anthropic client, seconds.
        on_retry: called before each retry of the anthropic client (default: the one set
            with :func:`notify_retries`, if any).

    Returns:
        A client with ``messages.create(...)``.

    Raises:
        ValueError: unknown backend.
        MissingAPIKeyError: the SDK finds no credentials (anthropic backend).
        MissingDependencyError: the ``anthropic`` package is not installed.
    """
    check_backend(backend)
    if backend == "offline":
        return OfflineClient()
    try:
        import anthropic
    except ImportError:
        raise MissingDependencyError(
            "the anthropic backend needs the 'anthropic' package; install it with "
            "pip install 'mimicagent[gen]' (or use --backend offline)"
        ) from None
    # Retries live in RetryingClient (one place, testable); the SDK's own are switched off.
    sdk = anthropic.Anthropic(max_retries=0, timeout=timeout_s)
    if not _has_credentials(sdk):
        raise MissingAPIKeyError(
            f"{API_KEY_ENV} is not set: the anthropic backend needs an API key; set "
            f"{API_KEY_ENV} (export {API_KEY_ENV}=sk-ant-...; or ANTHROPIC_AUTH_TOKEN) or use "
            "--backend offline for the built-in skills"
        )
    return RetryingClient(sdk, retry, on_retry=on_retry or _RETRY_NOTIFIER.get())


def _has_credentials(sdk: Any) -> bool:
    """Whether the SDK client resolved any credentials (API key, auth token or provider)."""
    return any(
        getattr(sdk, attr, None) is not None for attr in ("api_key", "auth_token", "credentials")
    )
