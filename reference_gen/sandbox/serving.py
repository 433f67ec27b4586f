"""The serving child of an :class:`~reference_gen.sandbox.isolated_function.IsolatedFunction`
(worker side): one program loaded and checked once, its function called on every request.

No state survives from one call to the next: every call gets a namespace of its own, the
program's top level executed afresh (its compiled code kept from the load), so a module-level
list a call appends to, a counter in a dict or a mutable default argument start over each time,
and the same inputs always give the same outputs. The next call's namespace is made right after
a reply is sent, under the same CPU timer and restricted builtins as a call, while the caller
works with the reply; an error it raises is that call's error.

Imports the standard library and its siblings only: the worker loads it by its path.
"""

from __future__ import annotations

import os
import time
from typing import Any

from . import framing, isolation, jobs, policy, restricted

_MAX_CALL_BYTES = 1 << 28
"""Largest request a serving child accepts, bytes."""


def serve(raw: dict[str, Any], env: restricted.Environment, out_fd: int) -> None:
    """Body of a serving child: load the program, say whether it loaded, then answer calls
    ``[8-byte length][8-byte header length][header JSON][array bytes]`` on
    :data:`~reference_gen.sandbox.isolation.READ_FD` with replies of the same shape on
    ``out_fd`` until its input closes; never returns."""
    np = env.np
    job = jobs.Job(raw, env)
    name = str(raw["function"])

    def reply(header: dict[str, Any], data: bytes = b"") -> None:
        framing.write_all(out_fd, framing.frame(framing.with_arrays(header, data)))

    fn = None
    try:
        g = jobs.load(job)
        restricted.disarm()
        fn = g.get(name)
        err = (
            None
            if callable(fn)
            else jobs.error(
                "missing_function",
                f"the program does not define {name}(ref) as a function",
                None,
                name,
            )
        )
    except jobs.Failed as failed:
        err = failed.error
    except BaseException as exc:
        restricted.disarm()
        err = job.exception_error(exc)
    if err is None:
        err = jobs.hidden_violation()
    reply({"ok": err is None, "error": err, "timings": job.timings})
    if err is not None:
        os._exit(0)
    job.function = name
    job.call = f"{name}(ref)"
    code = compile(job.source, policy.PROGRAM_FILENAME, "exec", dont_inherit=True)
    namespace: dict[str, Any] | BaseException = g  # the loaded one serves the first call
    restricted.violations.clear()
    while True:
        head = framing.read_exact(isolation.READ_FD, 8)
        if head is None or framing.length(head) > _MAX_CALL_BYTES:
            os._exit(0)
        payload = framing.read_exact(isolation.READ_FD, framing.length(head))
        if payload is None:
            os._exit(0)
        call, data = framing.split(payload)
        ref = jobs.decode_arrays(call, data, np)
        reply(*_answer(job, namespace, ref))
        del namespace, ref
        namespace = _fresh_namespace(job, code)


def _fresh_namespace(job: jobs.Job, code: Any) -> dict[str, Any] | BaseException:
    """The program's top level executed in a new namespace (armed as a call is), or what it
    raised; restricted violations recorded from here on count against the next call."""
    restricted.violations.clear()
    g = jobs.program_globals(job.env)
    restricted.arm(job.limits["cpu_s"])
    try:
        exec(code, g)
        restricted.disarm()
    except BaseException as exc:
        restricted.disarm()
        return exc
    return g


def _answer(
    job: jobs.Job, namespace: dict[str, Any] | BaseException, ref: Any
) -> tuple[dict[str, Any], bytes]:
    """The reply to one call: ``job.function(ref)`` in ``namespace``, its value as float64
    arrays, or the error (the namespace's own, when making it failed)."""
    name = str(job.function)
    if isinstance(namespace, BaseException):
        return {"ok": False, "error": job.exception_error(namespace)}, b""
    t0 = time.perf_counter()
    restricted.arm(job.limits["cpu_s"])
    try:
        value = namespace[name](ref)
        parts = _float_arrays(value if isinstance(value, dict) else {"": value}, job.env.np)
        restricted.disarm()
        hidden = jobs.hidden_violation()
    except jobs.BadValue as exc:
        restricted.disarm()
        return {
            "ok": False,
            "error": jobs.error(exc.kind, f"{name}(ref) returned {exc}", None, name),
        }, b""
    except BaseException as exc:
        restricted.disarm()
        return {"ok": False, "error": job.exception_error(exc)}, b""
    if hidden is not None:
        return {"ok": False, "error": hidden}, b""
    specs, blob = framing.lay_out(parts)
    ms = (time.perf_counter() - t0) * 1e3
    return {"ok": True, "arrays": specs, "dict": isinstance(value, dict), "call_ms": ms}, blob


def _float_arrays(outputs: dict[Any, Any], np: Any) -> list[tuple[dict[str, Any], bytes]]:
    """A served function's named outputs as float64 array parts; or raise what is unusable."""
    parts = []
    for key, v in outputs.items():
        if type(key) is not str or len(key) > policy.MAX_NAME:
            raise jobs.BadValue("bad_shape", "dict keys must be short strings")
        a = np.asarray(v)
        if a.dtype.kind not in "biuf":
            raise jobs.BadValue("bad_shape", f"{key or 'the value'} is not an array of numbers")
        a = np.ascontiguousarray(a, dtype="<f8")
        parts.append(({"name": key, "shape": list(a.shape)}, a.tobytes()))
    return parts
