"""One run's LLM calls: send each agent request, record it in the transcript, count tokens.

:class:`RunState` is the state the harness loop (:mod:`reference_gen.harness`) threads through
a generation: the client, the model, the :class:`~reference_gen.agents.llm.TokenBudget`, the
transcript and the progress callback. :meth:`RunState.call` turns client failures into
:class:`LLMRequestError` (the API refused for good) or :class:`LLMCallFailed` (anything else;
the run stops with the reason).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from reference_gen.agents import requests as agents
from reference_gen.agents.llm import OfflinePromptError, TokenBudget, response_text, response_usage

EventHandler = Callable[[str, dict[str, Any]], None]
"""``on_event(kind, data)``: progress callback; kinds are ``plan``, ``skill_tests``,
``call``, ``plan_revised`` (a modifier changed the plan), ``attempt``, ``saved`` and
``done``."""


class LLMRequestError(ValueError):
    """The API refused a request for a reason retrying cannot fix (bad key, unknown model)."""


class LLMCallFailed(RuntimeError):
    """A client call failed after the client's own retries; the run stops with the reason."""


_FATAL_STATUS = frozenset({400, 401, 403, 404})


def _is_fatal_api_error(exc: BaseException) -> bool:
    status = getattr(exc, "status_code", None)
    return isinstance(status, int) and status in _FATAL_STATUS


# --------------------------------------------------------------------------- one run


class RunState:
    """State of one generation: the client, the budget, the transcript and the events."""

    def __init__(
        self,
        client: Any,
        model: str,
        budget: TokenBudget,
        transcript: dict[str, Any],
        on_event: EventHandler | None,
    ) -> None:
        self.client = client
        self.model = model
        self.budget = budget
        self.transcript = transcript
        self.on_event = on_event
        self.by_role: dict[str, dict[str, int]] = {}
        self.last_stop_reason: str | None = None
        """The ``stop_reason`` of the last response (``end_turn``, ``max_tokens``, ...)."""

    def emit(self, kind: str, **data: Any) -> None:
        """Send one progress event to ``on_event`` (when set)."""
        if self.on_event is not None:
            self.on_event(kind, data)

    def call(self, request: agents.Request, attempt: int | None = None) -> str:
        """Send one request; record it, its reply, usage and time in the transcript.

        Raises:
            TokenBudgetExceeded: the budget was spent before this call.
            LLMRequestError: the API refused the request for good (key, model, request).
            OfflinePromptError: the offline backend does not know the prompt.
            LLMCallFailed: anything else the client raised (recorded first).
        """
        self.budget.check()
        self.last_stop_reason = None
        kwargs = request.create_kwargs(self.model)
        entry: dict[str, Any] = {
            "index": len(self.transcript["calls"]),
            "role": request.role,
            "attempt": attempt,
            "model": self.model,
            "max_tokens": request.max_tokens,
            "system": request.system,
            "messages": kwargs["messages"],
        }
        self.transcript["calls"].append(entry)
        t0 = time.perf_counter()
        try:
            response = self.client.messages.create(**kwargs)
        except Exception as exc:
            entry["seconds"] = round(time.perf_counter() - t0, 3)
            entry["error"] = f"{type(exc).__name__}: {exc}"
            if _is_fatal_api_error(exc):
                raise LLMRequestError(
                    f"the LLM API refused the {request.role} request: {type(exc).__name__}: "
                    f"{exc}; check ANTHROPIC_API_KEY and the model name (--model / MIMIC_MODEL)"
                ) from exc
            if isinstance(exc, OfflinePromptError):
                raise
            raise LLMCallFailed(f"{type(exc).__name__}: {exc}") from exc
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
        self.emit(
            "call",
            role=request.role,
            seconds=seconds,
            input_tokens=tin,
            output_tokens=tout,
            total_tokens=self.budget.total,
        )
        return text

    def tokens(self) -> dict[str, int]:
        """``{"input", "output", "total", "calls"}`` used so far."""
        t = self.budget.to_dict()
        return {
            "input": t["input"],
            "output": t["output"],
            "total": t["total"],
            "calls": t["calls"],
        }
