"""One job in the sandbox's child (worker side): load the program, do the job, say what failed.

Every job takes one path (:func:`run`): the program's top level is executed with the
restricted builtins under the CPU timer (:func:`load`; its code compiled with its attribute
assignments guarded, in a fresh namespace and context, numpy's global generator reseeded:
:func:`.restricted.new_namespace`), then the job kind's body does its work on the program's
globals, in the same context -- a trajectory job samples the trajectory functions at the
requested phases (:func:`_sample_trajectory`), a function job calls ``function(ref)`` once
(:func:`_call_function`) -- and whatever the program hid from us (a violation swallowed by a
bare ``except:``) is checked last. Errors come back as ``{"kind", "message", "line",
"function"}`` dicts saying where the program was (which function, which phase) when it
failed. The serving child of :mod:`.serving` loads its program the same way (:func:`load`)
and then answers calls, each in a namespace of its own (:func:`execute_top_level`).

Imports the standard library and its siblings only (numpy comes with the environment): the
worker loads it by its path.
"""

from __future__ import annotations

import builtins
import contextvars
import json
import math
import time
import types
from collections.abc import Callable
from typing import Any

from . import framing, policy, restricted

_MAX_DEPTH = 32
_ARRAY_DTYPES = {"f8": "<f8", "b1": "|b1"}


def error(
    kind: str, message: str, line: int | None = None, function: str | None = None
) -> dict[str, Any]:
    """An error as the child's reply carries it."""
    return {"kind": kind, "message": message, "line": line, "function": function}


class Failed(Exception):
    """The job ends with ``error`` (raised by our code, never by the program)."""

    def __init__(self, err: dict[str, Any]) -> None:
        super().__init__(err["message"])
        self.error = err


class Job:
    """One job's program and limits, and where the program is while it runs (for messages)."""

    def __init__(self, job: dict[str, Any], env: restricted.Environment) -> None:
        self.env = env
        self.np = env.np
        self.limits: dict[str, Any] = job["limits"]
        self.source: str = job["source"]
        self.lines = self.source.splitlines()
        self.timings: dict[str, float] = {}
        self.function: str | None = None
        """The program function being sampled or called."""
        self.phi: float | None = None
        """The phase being sampled (trajectory jobs)."""
        self.call: str | None = None
        """Set while a function job's function is called: ``"check(ref)"``."""
        self.code: types.CodeType | None = None
        """The program's compiled top level (:func:`load`)."""
        self.context = contextvars.Context()
        """The context the current namespace's top level and calls run in."""
        self.top_level_cpu_s = 0.0
        """CPU time the last execution of the top level took, seconds."""
        self.loaded = False
        """Set once a serving child has loaded the program: its top level then runs again for
        every call."""
        self.sealed = job.get("kind") in ("function", "serve")
        """A function program: it may change only what it made itself (:mod:`.restricted`)."""

    def program_line(self, exc: BaseException) -> tuple[int | None, str]:
        """The program line ``exc`` was raised at (its innermost program frame) and its text."""
        tb = exc.__traceback__
        line: int | None = None
        while tb is not None:
            if tb.tb_frame.f_code.co_filename == policy.PROGRAM_FILENAME:
                line = tb.tb_lineno
            tb = tb.tb_next
        if line is None:
            # SyntaxError-like exceptions carry their own line number.
            lineno = getattr(exc, "lineno", None)
            if (
                isinstance(lineno, int)
                and getattr(exc, "filename", None) == policy.PROGRAM_FILENAME
            ):
                line = lineno
        text = ""
        if line is not None and 1 <= line <= len(self.lines):
            text = self.lines[line - 1].strip()
        return line, text

    def where(self, line: int | None, text: str) -> str:
        """``"in foot_positions(phi=0.25) at line 12: `...`"``."""
        parts = []
        if self.call is not None:
            parts.append(f"in {self.call}")
        elif self.function is not None and self.phi is not None:
            parts.append(f"in {self.function}(phi={_fmt_phi(self.phi)})")
        elif self.function is None:
            parts.append("in the program's top-level code")
        if line is not None:
            parts.append(f"at line {line}" + (f": `{text}`" if text else ""))
        return " ".join(parts)

    def exception_error(self, exc: BaseException) -> dict[str, Any]:
        """What the program's exception ``exc`` means, and where it was raised."""
        line, text = self.program_line(exc)
        where = self.where(line, text)
        fn = self.function
        if isinstance(exc, restricted.Violation):
            return error(exc.kind, f"{exc.message} ({where})", line, fn)
        if isinstance(exc, restricted.CpuTimeLimit):
            return error(
                "timeout", policy.cpu_limit_message(self.limits["cpu_s"], f" ({where})"), line, fn
            )
        if isinstance(exc, MemoryError):
            message = policy.memory_limit_message(self.limits["memory_bytes"], f" ({where})")
            return error("memory", message, line, fn)
        message = f"{type(exc).__name__}: {exc}"
        if isinstance(exc, NameError):
            missing = getattr(exc, "name", None)
            if isinstance(missing, str) and hasattr(builtins, missing):
                message += (
                    f" (the builtin {missing!r} is not available in the sandbox; only basic "
                    "builtins, math and numpy are)"
                )
        if self.call is not None:
            head = f"{self.call} raised {message}"
        elif fn is not None and self.phi is not None:
            head = f"{fn}(phi={_fmt_phi(self.phi)}) raised {message}"
        else:
            when = "while its top level ran again for a call" if self.loaded else "while loading"
            head = f"the program raised {message} {when} ({where})"
            return error("exception", head, line, fn)
        if line is not None:
            head += f" at line {line}" + (f": `{text}`" if text else "")
        return error("exception", head, line, fn)


def _fmt_phi(phi: float) -> str:
    return f"{phi:.4g}"


def _short_repr(v: Any) -> str:
    try:
        r = repr(v)
    except Exception:
        r = f"<{type(v).__name__}>"
    return r if len(r) <= 80 else r[:77] + "..."


def _definition_line(fn: Any) -> int | None:
    """The line a program function is defined at (None for anything not from the program)."""
    code = getattr(fn, "__code__", None)
    if getattr(code, "co_filename", None) != policy.PROGRAM_FILENAME:
        return None
    return getattr(code, "co_firstlineno", None)


def hidden_violation() -> dict[str, Any] | None:
    """The first violation the program hid (e.g. with a bare ``except:``), if any."""
    if not restricted.violations:
        return None
    v = restricted.violations[0]
    where = f" (line {v.line})" if v.line is not None else ""
    return error(v.kind, v.message + where, v.line)


# --------------------------------------------------------------------------- the one path


def load(job: Job) -> dict[str, Any]:
    """Arm the CPU timer, compile the program and execute its top level with the restricted
    builtins; returns its globals (the timer keeps running).

    Raises:
        Failed: the program does not compile (what its top level raises propagates).
    """
    restricted.sealed = job.sealed
    restricted.arm(job.limits["cpu_s"])
    t0 = time.perf_counter()
    try:
        job.code = restricted.compile_program(job.source, guard_attributes=job.sealed)
    except SyntaxError as exc:
        restricted.disarm()
        raise Failed(error("syntax", f"SyntaxError: {exc.msg}", exc.lineno)) from None
    g = execute_top_level(job)
    job.timings["exec"] = (time.perf_counter() - t0) * 1e3
    job.timings["top_level"] = job.top_level_cpu_s * 1e3
    return g


def execute_top_level(job: Job) -> dict[str, Any]:
    """The program's compiled top level executed in a new namespace and context
    (:func:`.restricted.new_namespace`, which becomes ``job.context``); its CPU time is
    ``job.top_level_cpu_s``. The caller arms the CPU timer; what the program raises propagates.
    """
    g, job.context = restricted.new_namespace(job.env)
    # the thread's clock: with the CPU timer armed, the process's clock advances in 4 ms ticks
    cpu0 = time.thread_time()
    job.context.run(exec, job.code, g)
    job.top_level_cpu_s = time.thread_time() - cpu0
    return g


Body = Callable[[Job, dict[str, Any]], tuple[dict[str, Any], list[bytes]]]
"""A job kind's work on the loaded program: its reply header (without ``ok``) and blobs."""


def run(
    raw: dict[str, Any], env: restricted.Environment, data: bytes = b""
) -> tuple[dict[str, Any], list[bytes]]:
    """Run one trajectory or function job in this (isolated) child: ``(header, blobs)``."""
    job = Job(raw, env)
    # the job's own inputs are decoded before the program runs (a malformed job is the
    # sandbox's failure, not the program's)
    if raw.get("kind") == "function":
        body = _function_body(raw, data, env.np)
    else:
        body = _trajectory_body(raw)
    try:
        g = load(job)
        header, blobs = job.context.run(body, job, g)
        restricted.disarm()
    except Failed as failed:
        restricted.disarm()
        return {"ok": False, "error": failed.error}, []
    except BaseException as exc:
        restricted.disarm()
        return {"ok": False, "error": job.exception_error(exc)}, []
    hidden = hidden_violation()
    if hidden is not None:
        return {"ok": False, "error": hidden}, []
    return {"ok": True, **header, "timings": job.timings}, blobs


# --------------------------------------------------------------------------- trajectory jobs


def _trajectory_body(raw: dict[str, Any]) -> Body:
    phases = [float(p) for p in raw["phases"]]
    wheels = bool(raw.get("wheels"))

    def body(job: Job, g: dict[str, Any]) -> tuple[dict[str, Any], list[bytes]]:
        names = _trajectory_functions(g, wheels)
        constants = _constants(g, job.np)
        t1 = time.perf_counter()
        parts = []
        for name in names:
            out = _sample(job, g[name], name, phases)
            spec = {"name": name, "shape": list(out.shape)}
            parts.append((spec, job.np.ascontiguousarray(out, dtype="<f8").tobytes()))
        job.timings["sampling"] = (time.perf_counter() - t1) * 1e3
        specs, blob = framing.lay_out(parts)
        return {"constants": constants, "arrays": specs}, [blob]

    return body


def _trajectory_functions(g: dict[str, Any], wheels: bool) -> list[str]:
    """The trajectory functions the program defines, in reply order; or raise what is missing."""
    missing = [n for n in ("base_position", "base_orientation") if n not in g]
    if "foot_positions" not in g and "joint_positions" not in g:
        missing.append("foot_positions (or joint_positions)")
    missing += [c for c in ("DURATION", "CYCLIC", "AERIAL") if c not in g]
    if missing:
        raise Failed(
            error(
                "missing_function",
                f"the program does not define {', '.join(missing)}. {policy.REQUIRED_TEXT}",
                function=missing[0].split(" ")[0],
            )
        )
    names = ["base_position", "base_orientation"]
    names += [n for n in ("foot_positions", "joint_positions") if n in g]
    if wheels and "wheel_velocities" in g:
        names.append("wheel_velocities")
    for n in names:
        if not callable(g[n]):
            raise Failed(
                error(
                    "missing_function",
                    f"{n} is defined but is not a function (got {type(g[n]).__name__}); "
                    f"define it as `def {n}(phi): ...`. {policy.REQUIRED_TEXT}",
                    function=n,
                )
            )
    return names


def _constants(g: dict[str, Any], np: Any) -> dict[str, Any]:
    """``DURATION``, ``CYCLIC`` and ``AERIAL`` as plain values; or raise which is wrong."""
    d = g["DURATION"]
    if isinstance(d, (bool, np.bool_)) or not isinstance(d, (int, float, np.integer, np.floating)):
        raise Failed(
            error(
                "bad_constant",
                f"DURATION must be a positive number of seconds, got {_short_repr(d)} "
                f"({type(d).__name__})",
                function="DURATION",
            )
        )
    fd = float(d)
    if not math.isfinite(fd) or fd <= 0.0:
        raise Failed(
            error(
                "bad_constant",
                f"DURATION must be a positive, finite number of seconds, got {fd!r}",
                function="DURATION",
            )
        )
    if not policy.MIN_DURATION_S <= fd <= policy.MAX_DURATION_S:
        raise Failed(
            error(
                "bad_constant",
                f"DURATION must be between {policy.MIN_DURATION_S:g} and "
                f"{policy.MAX_DURATION_S:g} s, got {fd:g}",
                function="DURATION",
            )
        )
    for name in ("CYCLIC", "AERIAL"):
        v = g[name]
        if not isinstance(v, (bool, np.bool_)):
            raise Failed(
                error(
                    "bad_constant",
                    f"{name} must be True or False, got {_short_repr(v)} ({type(v).__name__})",
                    function=name,
                )
            )
    return {"DURATION": fd, "CYCLIC": bool(g["CYCLIC"]), "AERIAL": bool(g["AERIAL"])}


def _sample(job: Job, fn: Any, name: str, phases: list[float]) -> Any:
    """``fn`` at every phase as one float64 array; or raise the first bad value."""
    np = job.np
    shape, desc = policy.SHAPES[name]
    out = np.empty((len(phases), *shape), dtype=np.float64)
    def_line = _definition_line(fn)
    job.function = name
    for i, phi in enumerate(phases):
        job.phi = phi
        value = fn(phi)  # what it raises is the program's exception, at this phase
        try:
            arr = np.asarray(value)
            if arr.dtype.kind not in "biuf":
                raise TypeError(f"dtype {arr.dtype}")
        except (restricted.CpuTimeLimit, MemoryError, restricted.Violation):
            raise
        except BaseException as exc:
            raise Failed(
                error(
                    "bad_shape",
                    f"{name}(phi) must return {desc} as real numbers (shape {shape}); at "
                    f"phi={_fmt_phi(phi)} it returned {_short_repr(value)} of type "
                    f"{type(value).__name__}, which is not an array of numbers ({exc})",
                    def_line,
                    name,
                )
            ) from None
        if arr.shape != shape:
            raise Failed(
                error(
                    "bad_shape",
                    f"{name}(phi) must return {desc}, shape {shape}; at phi={_fmt_phi(phi)} it "
                    f"returned shape {tuple(arr.shape)}",
                    def_line,
                    name,
                )
            )
        out[i] = arr
        if not np.isfinite(out[i]).all():
            raise Failed(
                error(
                    "non_finite",
                    f"{name}(phi) returned a non-finite value (nan or inf) at "
                    f"phi={_fmt_phi(phi)} (sample {i}): {_short_repr(arr.tolist())}; check "
                    "divisions, sqrt/log/acos domains and tan near pi/2",
                    def_line,
                    name,
                )
            )
    job.function = None
    job.phi = None
    return out


# --------------------------------------------------------------------------- function jobs


def decode_arrays(spec: dict[str, Any], data: bytes, np: Any) -> types.MappingProxyType:
    """A function job's (or call's) arrays, read-only, and scalars, as the read-only ``ref``."""
    out: dict[str, Any] = {}
    for a in spec.get("arrays") or ():
        dtype = _ARRAY_DTYPES[a["dtype"]] if "dtype" in a else "<f8"
        offset, count, shape = framing.locate(a, data, np.dtype(dtype).itemsize)
        arr = np.frombuffer(data, dtype=dtype, count=count, offset=offset).reshape(shape)
        arr.setflags(write=False)
        out[str(a["name"])] = arr
    for name, value in (spec.get("scalars") or {}).items():
        out[str(name)] = value if isinstance(value, bool) else float(value)
    return types.MappingProxyType(out)


def _function_body(raw: dict[str, Any], data: bytes, np: Any) -> Body:
    name = str(raw["function"])
    ref = decode_arrays(raw, data, np)

    def body(job: Job, g: dict[str, Any]) -> tuple[dict[str, Any], list[bytes]]:
        fn = g.get(name)
        if fn is None or not callable(fn):
            what = "does not define" if fn is None else "defines, but not as a function,"
            raise Failed(
                error(
                    "missing_function",
                    f"the program {what} {name}; define it as `def {name}(ref): ...`",
                    function=name,
                )
            )
        def_line = _definition_line(fn)
        job.function = name
        job.call = f"{name}(ref)"
        t1 = time.perf_counter()
        value = fn(ref)
        try:
            value = _jsonable(value, job.np)
            text = json.dumps(value, allow_nan=False)
        except BadValue as exc:
            message = f"{name}(ref) returned an unusable value: {exc}"
            raise Failed(error(exc.kind, message, def_line, name)) from None
        job.timings["call"] = (time.perf_counter() - t1) * 1e3
        if len(text) > policy.MAX_FUNCTION_REPLY:
            raise Failed(
                error(
                    "bad_shape",
                    f"{name}(ref) returned a value of {len(text)} bytes of JSON, more than the "
                    f"limit of {policy.MAX_FUNCTION_REPLY}",
                    def_line,
                    name,
                )
            )
        return {"value": value}, []

    return body


class BadValue(Exception):
    """A function's return value is not usable (``kind``: the error kind)."""

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        self.kind = kind


def _jsonable(value: Any, np: Any, depth: int = 0) -> Any:
    """``value`` as plain JSON data (numpy scalars and numeric arrays converted), or raise."""
    if depth > _MAX_DEPTH:
        raise BadValue("bad_shape", f"it is nested more than {_MAX_DEPTH} levels deep")
    t = type(value)
    if value is None or t is bool or t is str or t is int:
        return value
    if t is float or isinstance(value, np.floating):
        f = float(value)
        if not math.isfinite(f):
            raise BadValue("non_finite", f"it contains a non-finite number ({f!r})")
        return f
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.ndarray) and value.dtype.kind in "biuf":
        return _jsonable(value.tolist(), np, depth)
    if t is list or t is tuple:
        return [_jsonable(v, np, depth + 1) for v in value]
    if t is dict:
        out = {}
        for k, v in value.items():
            if type(k) is not str:
                raise BadValue("bad_shape", f"it has a dict key of type {type(k).__name__}")
            out[k] = _jsonable(v, np, depth + 1)
        return out
    raise BadValue(
        "bad_shape",
        f"it contains {_short_repr(value)} of type {t.__name__}; return numbers, booleans, "
        "strings, lists/tuples or dicts of them (numpy scalars and numeric arrays are "
        "converted)",
    )


def run_unguarded(raw: dict[str, Any], env: restricted.Environment) -> dict[str, Any]:
    """Test-only: run ``raw["source"]`` with the real builtins, no static check and no
    Python-level guard, inside the isolated child; reply ``RESULT`` (JSON data) or the error.
    """
    if not env.allow_unguarded:
        return {"ok": False, "error": error("sandbox", "unguarded jobs are not enabled")}
    g: dict[str, Any] = {"__builtins__": builtins, "__name__": "__unguarded__"}
    try:
        exec(compile(raw["source"], policy.PROGRAM_FILENAME, "exec"), g)
        value = _jsonable(g.get("RESULT"), env.np)
    except BaseException as exc:
        return {"ok": False, "error": error("exception", f"{type(exc).__name__}: {exc}")}
    return {"ok": True, "value": value}
