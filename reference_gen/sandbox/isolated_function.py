"""A long-lived isolated child computing one batched function of numpy arrays.

For LLM-written code that runs every env step (Eureka-style reward programs), forking a child
per call is too slow, and running the code in the env's process is not safe. An
:class:`IsolatedFunction` starts one sandbox worker whose child loads the program once -- same
static check, restricted builtins, numpy proxy and OS layer (:mod:`reference_gen.sandbox.isolation`)
as trajectory programs -- then answers calls over its pipes: the arrays go in as raw float64
/ bool bytes (read-only in the child), the result comes back as float64 arrays. Nothing is
pickled; every reply's length is capped before it is read.

    with IsolatedFunction(limits) as reward:
        reward.start(source, "compute_reward")
        r = reward({"joint_pos": q, "ref_joint_pos": q_ref})    # (N,) float64

The function receives a read-only mapping of the arrays and returns an array, or a dict of
named arrays (then the call returns a dict). It keeps no state between calls: each call runs in
a namespace of its own, the program's top level executed afresh, with numpy's global generator
reseeded, and nothing the namespaces share takes attributes (:mod:`.serving`,
:mod:`.restricted`); the same inputs give the same outputs, unless the program draws OS
entropy (an unseeded ``np.random.default_rng()``). Since the top level runs before every call,
:meth:`IsolatedFunction.start` refuses a program whose top level takes more than
``max_top_level_s`` of CPU. A call that raises, returns something else or exceeds
``limits.cpu_s`` raises :class:`IsolatedFunctionError` and the child keeps serving; one that
exceeds ``limits.wall_s`` kills the child (the next call needs a new :meth:`start`).
:meth:`IsolatedFunction.close` ends the child by closing its pipe, so that its worker reaps it
and exits and this process reaps the worker: the child's CPU time then counts in this
process's ``RUSAGE_CHILDREN`` (unless the child is still busy after the worker's one-second
grace: then both are killed, so that close never hangs, and that child's time is not counted).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from reference_gen.sandbox import framing, policy, static
from reference_gen.sandbox.api import NO_ISOLATION, process_unsafe_no_isolation
from reference_gen.sandbox.decode import clean_error
from reference_gen.sandbox.inputs import limits_json, pack_function_inputs
from reference_gen.sandbox.policy import SandboxLimits
from reference_gen.sandbox.results import ProgramError
from reference_gen.sandbox.transport import _Worker, _WorkerDied

_LIFETIME_CPU_S = 7 * 24 * 3600.0
"""RLIMIT_CPU backstop of a serving child (each call has its own CPU timer)."""


MAX_TOP_LEVEL_S = 0.01
"""Default CPU time a served program's top level may take (measured when it loads), seconds.
It runs again before every call, so it is a cost per call: 10 ms is ~45 times the costliest
hand-written reward program's top level at its load in the child (76-221 us: the first
execution, the dearest), so imports, constants and tables of that kind pass with room to
spare, while a top level at the bound already costs several control steps of the ``Eureka…``
envs (1-3 ms each at N = 1-16 on the 2-core development machine)."""

_DEFAULT_LIMITS = SandboxLimits(cpu_s=1.0, wall_s=5.0)


class IsolatedFunctionError(RuntimeError):
    """A call or the start failed; ``error`` says how (a :class:`ProgramError`)."""

    def __init__(self, error: ProgramError) -> None:
        super().__init__(str(error))
        self.error = error


class IsolatedFunction:
    """One program function served by an isolated child for many calls.

    Args:
        limits: ``cpu_s`` and ``wall_s`` bound each call (and the program's loading),
            ``memory_bytes`` the child's address space, ``max_source_bytes`` the source.
        max_top_level_s: CPU time the program's top level may take (it runs before every
            call); :meth:`start` refuses a program whose top level took longer at its load.
        unsafe_no_isolation: run even where seccomp is unavailable (not recommended);
            ``None`` (default): this process's choice when :meth:`start` runs
            (:func:`reference_gen.sandbox.require_isolation`, off unless opted in).
    """

    def __init__(
        self,
        limits: SandboxLimits = _DEFAULT_LIMITS,
        *,
        max_top_level_s: float = MAX_TOP_LEVEL_S,
        unsafe_no_isolation: bool | None = None,
    ) -> None:
        self.limits = limits
        self.max_top_level_s = float(max_top_level_s)
        self.unsafe_no_isolation = unsafe_no_isolation
        self._worker: _Worker | None = None
        self.function: str | None = None
        self.isolation: dict[str, Any] = {}

    def __enter__(self) -> IsolatedFunction:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def start(self, source: str, function: str) -> None:
        """Check and load ``source`` in a fresh isolated child serving ``function(ref)``.

        Raises:
            IsolatedFunctionError: the program fails the static check, cannot be loaded,
                does not define ``function``, its top level takes more than
                ``max_top_level_s`` (kind ``timeout``), or seccomp is unavailable (and not
                unsafe).
        """
        self.close()
        packed = pack_function_inputs(function, {}, None)
        if isinstance(packed, ProgramError):
            raise IsolatedFunctionError(packed)
        error, _ = static.check_source(
            source, self.limits.max_source_bytes, methods=policy.CLASS_METHOD_NAMES
        )
        if error is not None:
            raise IsolatedFunctionError(error)
        worker = _Worker()
        self.isolation = dict(worker.isolation)
        unsafe = self.unsafe_no_isolation
        if unsafe is None:
            unsafe = process_unsafe_no_isolation()
        if not worker.isolation["seccomp"] and not unsafe:
            worker.kill()
            why = "; ".join(worker.isolation["problems"]) or "seccomp unavailable"
            raise IsolatedFunctionError(ProgramError("sandbox", NO_ISOLATION.format(why=why)))
        limits = {
            **limits_json(self.limits),
            "total_cpu_s": _LIFETIME_CPU_S,
            "top_level_cpu_s": self.max_top_level_s,
        }
        job = {"kind": "serve", "source": source, "function": function, "limits": limits}
        self._worker = worker
        header, _ = self._exchange(framing.with_arrays(job))
        if not header.get("ok"):
            self.close()
            raise IsolatedFunctionError(clean_error(header.get("error"), {}))
        self.function = function

    def __call__(self, arrays: Mapping[str, np.ndarray]) -> Any:
        """Call the function on ``arrays``; returns a float64 array (or a dict of them).

        Raises:
            IsolatedFunctionError: the call failed (the message says how and where).
        """
        if self._worker is None or self.function is None:
            raise IsolatedFunctionError(ProgramError("sandbox", "call start() first"))
        packed = pack_function_inputs(self.function, dict(arrays), None)
        if isinstance(packed, ProgramError):
            raise IsolatedFunctionError(packed)
        specs, data, _ = packed
        header, body = self._exchange(framing.with_arrays({"arrays": specs}, data))
        if not header.get("ok"):
            raise IsolatedFunctionError(clean_error(header.get("error"), {}))
        try:
            return _reply_value(header, body)
        except Exception as exc:  # a forged or broken reply: whatever it breaks, stop the child
            self._kill()
            raise IsolatedFunctionError(
                ProgramError(
                    "sandbox",
                    f"the isolated child sent a malformed reply ({type(exc).__name__}: "
                    f"{str(exc)[:200]}) and was stopped",
                )
            ) from None

    def _exchange(self, payload: bytes) -> tuple[dict[str, Any], bytes]:
        worker = self._worker
        assert worker is not None
        deadline = time.monotonic() + self.limits.wall_s
        try:
            worker.send(payload, deadline)
            header, body = framing.split(worker.recv(deadline, policy.MAX_CALL_REPLY))
            if not isinstance(header, dict):
                raise ValueError("the reply header is not an object")
            return header, body
        except TimeoutError:
            self._kill()
            raise IsolatedFunctionError(
                ProgramError(
                    "timeout",
                    policy.wall_limit_message(
                        self.limits.wall_s,
                        " and was killed",
                        subject=self.function or "the program",
                    ),
                )
            ) from None
        except (_WorkerDied, ValueError, RecursionError) as exc:  # RecursionError: deep JSON
            self._kill()
            raise IsolatedFunctionError(
                ProgramError("sandbox", f"the isolated child failed: {exc}")
            ) from None

    def close(self) -> None:
        """Stop the child: closing its pipe ends it, and the worker reaps it and exits (killed
        if it lingers), so the child's CPU time reaches this process's ``RUSAGE_CHILDREN``."""
        worker, self._worker = self._worker, None
        self.function = None
        if worker is not None:
            worker.close()

    def _kill(self) -> None:
        """Stop a child that may be busy (a call past its wall-clock limit, a broken reply):
        the worker is killed at once, and the child with it (its parent-death signal)."""
        worker, self._worker = self._worker, None
        self.function = None
        if worker is not None:
            worker.kill()


def _reply_value(header: dict[str, Any], body: bytes) -> Any:
    """The value of a call's reply: a float64 array, or a dict of them (``header["dict"]``).

    Raises:
        Exception: the reply is malformed, in any way (the caller stops the child).
    """
    specs = header.get("arrays") or []
    if not isinstance(specs, list) or not all(isinstance(spec, dict) for spec in specs):
        raise ValueError("the reply's arrays are not a list of specs")
    out: dict[str, np.ndarray] = {}
    for spec in specs:
        name = spec["name"]
        if not isinstance(name, str):
            raise ValueError("an array of the reply has no name")
        offset, count, shape = framing.locate(spec, body, 8)
        out[name] = np.frombuffer(body, dtype="<f8", count=count, offset=offset).reshape(shape)
    out = {name: a.copy() for name, a in out.items()}
    return out if header.get("dict") else out.get("", np.empty(0))
