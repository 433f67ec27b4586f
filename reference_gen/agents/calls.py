"""One run's LLM calls: send each agent request, record it, count tokens.

:class:`RunState` is the state the harness loop (:mod:`reference_gen.harness`) threads through
a generation: the client, the model, the :class:`~reference_gen.agents.llm.TokenBudget`, the
list the calls are recorded in (the run's ``GenerationResult.calls``, or a search's transcript)
and the progress callback. :meth:`RunState.call` turns client failures into
:class:`LLMRequestError` (the API refused the run's first request for good: key, model,
request) or :class:`LLMCallFailed` (anything else, and any refusal once a call has
succeeded; the run stops with the reason and keeps what it made), and a reply the model
declined to give (``stop_reason`` ``"refusal"``) into :class:`LLMRefusal`, an
:class:`LLMCallFailed`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from reference_gen.agents import requests as agents
from reference_gen.agents.llm import (
    MODEL_ENV,
    OfflinePromptError,
    TokenBudget,
    calling,
    response_text,
    response_usage,
)

EventHandler = Callable[[str, dict[str, Any]], None]
"""``on_event(kind, data)``: progress callback; kinds are ``started`` (the client is made:
``model``, ``backend``), ``plan``, ``skill_tests``,
``call``, ``plan_revised`` (a modifier changed the plan), ``attempt``, ``saved`` and
``done``."""


class LLMRequestError(ValueError):
    """The API refused a run's first request for a reason retrying cannot fix (bad key,
    unknown model, a request it rejects)."""


class LLMCallFailed(RuntimeError):
    """A client call failed after the client's own retries; the run stops with the reason."""


class LLMRefusal(LLMCallFailed):
    """The model declined to answer (``stop_reason`` ``"refusal"``); asking again with the
    same prompt would not help, so the run stops with this reason."""


FATAL_STATUS: frozenset[int] = frozenset({400, 401, 403, 404, 413})
"""HTTP statuses that retrying cannot cure: a rejected or too large request, the key, the
model."""


def _status(exc: BaseException) -> int | None:
    status = getattr(exc, "status_code", None)
    return status if isinstance(status, int) else None


def _api_message(exc: BaseException) -> str:
    """The API's own error message (``error.message`` of the body), else ``str(exc)``."""
    body = getattr(exc, "body", None)
    if isinstance(body, dict):
        err = body.get("error")
        if isinstance(err, dict) and isinstance(err.get("message"), str):
            return err["message"]
    return str(exc)


def api_error_hint(exc: BaseException) -> str:
    """What to do about an API error, by its HTTP status ("" when there is no advice)."""
    status = _status(exc)
    if status in (401, 403):
        return "check the API key (ANTHROPIC_API_KEY or ANTHROPIC_AUTH_TOKEN) and its access"
    if status == 404:
        return f"check the model name (--model / {MODEL_ENV})"
    if status in (400, 413):
        return f"the request was rejected: {_api_message(exc)}"
    if status in (429, 529) or (status is not None and status >= 500):
        return "the API is busy or failing; try again later"
    if any(c.__name__ in ("APIConnectionError", "APITimeoutError") for c in type(exc).__mro__):
        return "check the network connection (and ANTHROPIC_BASE_URL, if set)"
    return ""


def describe_api_error(exc: BaseException, what: str = "request") -> str:
    """One line naming the API error, the call it failed (``what``) and the fix::

    OverloadedError 529: Overloaded (gave up after 7 tries in 41 s) on the coder request;
    the API is busy or failing; try again later
    BadRequestError 400 on the modifier request; the request was rejected: prompt is too
    long: 210000 tokens > 200000 maximum
    """
    status = _status(exc)
    head = type(exc).__name__ + (f" {status}" if status is not None else "")
    if status not in (400, 413):  # their hint quotes the message
        head += f": {_api_message(exc)}"
    notes = "; ".join(getattr(exc, "__notes__", ()))
    if notes:
        head += f" ({notes})"
    hint = api_error_hint(exc)
    return f"{head} on the {what}" + (f"; {hint}" if hint else "")


# --------------------------------------------------------------------------- one run


class RunState:
    """State of one generation: the client, the budget, the call records and the events."""

    def __init__(
        self,
        client: Any,
        model: str,
        budget: TokenBudget,
        calls: list[dict[str, Any]],
        on_event: EventHandler | None,
    ) -> None:
        self.client = client
        self.model = model
        self.budget = budget
        self.calls = calls
        """Every request with its reply, usage, time and error, appended as it is sent."""
        self.on_event = on_event
        self.by_role: dict[str, dict[str, int]] = {}
        self.last_stop_reason: str | None = None
        """The ``stop_reason`` of the last response (``end_turn``, ``max_tokens``, ...)."""
        self.succeeded = 0
        """Calls that got a response; once one has, no API error is a :class:`LLMRequestError`."""

    def emit(self, kind: str, **data: Any) -> None:
        """Send one progress event to ``on_event`` (when set)."""
        if self.on_event is not None:
            self.on_event(kind, data)

    def call(self, request: agents.Request, attempt: int | None = None) -> str:
        """Send one request; record it, its reply, usage and time in :attr:`calls`.

        Raises:
            TokenBudgetExceeded: the budget was spent before this call.
            LLMRequestError: the API refused the run's first request for good (key, model,
                request).
            OfflinePromptError: the offline backend does not know the prompt.
            LLMRefusal: the model declined to answer (recorded, tokens counted).
            LLMCallFailed: anything else the client raised, and a refusal for good after a
                call of this run succeeded (recorded first).
        """
        self.budget.check()
        self.last_stop_reason = None
        kwargs = request.create_kwargs(self.model)
        entry: dict[str, Any] = {
            "index": len(self.calls),
            "role": request.role,
            "attempt": attempt,
            "model": self.model,
            "max_tokens": request.max_tokens,
            "system": request.system,
            "messages": kwargs["messages"],
        }
        self.calls.append(entry)
        t0 = time.perf_counter()
        try:
            with calling(request.role):
                response = self.client.messages.create(**kwargs)
        except Exception as exc:
            entry["seconds"] = round(time.perf_counter() - t0, 3)
            entry["error"] = f"{type(exc).__name__}: {exc}"
            if isinstance(exc, OfflinePromptError):
                raise
            line = describe_api_error(exc, f"{request.role} request")
            if _status(exc) in FATAL_STATUS and not self.succeeded:
                raise LLMRequestError(line) from exc
            raise LLMCallFailed(line) from exc
        seconds = time.perf_counter() - t0
        text = response_text(response)
        tin, tout = response_usage(response)
        self.budget.add(tin, tout)
        role = self.by_role.setdefault(request.role, {"input": 0, "output": 0, "calls": 0})
        role["input"] += tin
        role["output"] += tout
        role["calls"] += 1
        stop = getattr(response, "stop_reason", None)
        self.last_stop_reason = stop if isinstance(stop, str) else None
        entry.update(
            response=text,
            stop_reason=self.last_stop_reason,
            usage={"input_tokens": tin, "output_tokens": tout},
            seconds=round(seconds, 3),
            error=None,
        )
        self.succeeded += 1
        self.emit(
            "call",
            role=request.role,
            seconds=seconds,
            input_tokens=tin,
            output_tokens=tout,
            total_tokens=self.budget.total,
            stop_reason=self.last_stop_reason,
        )
        if self.last_stop_reason == "refusal":
            raise LLMRefusal(
                f"the model declined the {request.role} request (stop_reason 'refusal'); "
                "rephrase the prompt or try another model (--model)"
            )
        return text

    def attempt_tokens(self, attempt: int) -> dict[str, int]:
        """``{"input", "output"}`` of the calls recorded for ``attempt`` so far."""
        mine = [c for c in self.calls if c.get("attempt") == attempt and c.get("usage")]
        return {
            "input": sum(c["usage"]["input_tokens"] for c in mine),
            "output": sum(c["usage"]["output_tokens"] for c in mine),
        }

    def tokens(self) -> dict[str, int]:
        """``{"input", "output", "total", "calls"}`` used so far."""
        t = self.budget.to_dict()
        return {
            "input": t["input"],
            "output": t["output"],
            "total": t["total"],
            "calls": t["calls"],
        }
