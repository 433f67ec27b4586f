"""Run LLM-written trajectory programs in a separate, resource-limited process.

A trajectory program (docs/design.md, "Trajectory program") is Python source defining, as functions
of the phase ``phi`` in [0, 1], ``base_position``, ``base_orientation``, ``foot_positions`` or
``joint_positions`` (both may be defined; both are sampled and returned), optionally
``wheel_velocities`` (wheeled robots only), and the constants ``DURATION``, ``CYCLIC`` and
``AERIAL``. :func:`run_program` executes it and samples every function at the given phases;
whatever goes wrong comes back as a :class:`~reference_gen.validation.report.ProgramError` in the
:class:`SandboxResult`, never as an exception, and the call never hangs.

Security model
--------------
The programs come from an LLM; some may be adversarial (by accident or by prompt injection).
Python offers no in-process sandbox, so the layer that must hold is the operating system's;
the Python-level layers are defence in depth and the source of good error messages.

1. **Static check** (:mod:`reference_gen.sandbox.static`, in the caller, nothing executed; one
   linear pass, bounded in nodes, attribute-chain depth and CPU time): the source must parse;
   only ``math`` and numpy's math modules may be imported; ``eval``, ``exec``, ``open``,
   ``__import__``, ``globals``, ``setattr`` ... are refused; so is every identifier starting
   with ``__`` wherever it appears (no special methods such as ``__array_interface__`` in a
   class body), any attribute starting with ``_``, frame / code attributes, ``.ctypes``,
   ``.tofile``, numpy's file IO and non-math parts, and ``str.format`` fields that read
   attributes or items.
2. **Restricted execution** (in the child): a small ``__builtins__`` (``print`` discards;
   ``getattr`` / ``hasattr`` take only exact ``str`` names and refuse the attributes above),
   an ``__import__`` handing out proxies of ``math`` and ``numpy`` without file IO, and a CPU
   timer that interrupts the program with a precise time-out message.
3. **OS isolation** (:mod:`reference_gen.sandbox.isolation`): a warm worker (``python -I``, a
   minimal
   environment without the caller's secrets, not dumpable, in its own network / IPC / UTS /
   mount namespaces) ``fork()``\\ s a fresh child per program which, before the program is
   loaded, takes its own process group, chroots into an empty read-only tmpfs, sets its
   resource limits, drops every capability and (as root) switches to uid/gid 65534 without
   supplementary groups, sets ``no_new_privs`` and installs a seccomp-BPF allow-list: the
   child can write its reply pipe, manage memory without executable mappings, use clocks,
   signals and futexes, and exit; every other system call (``open``, ``socket``, ``clone``,
   ``execve``, ``kill`` of others, ``ptrace``, ``mkdir``, ``unlink`` ...) fails with EPERM.
   The worker kills the child's process group at the end of each job and at the wall-clock
   limit; the child dies with its worker (pdeathsig); the caller kills and restarts a worker
   that stops answering. :meth:`Sandbox.isolation` lists the layers that are active; where
   seccomp is unavailable, programs are refused unless ``unsafe_no_isolation`` is set.
4. **Untrusted output**: the child sends a JSON header and raw float64 bytes (never a pickle),
   every reply's declared length is capped before it is read, and the caller re-checks every
   array's shape and finiteness and every constant's type.

numpy's C code imports its helpers through the calling program's ``__import__``; such imports
(not ``import`` statements) are let through for modules already loaded. The child cannot open
files, so numpy modules loaded lazily are imported by the worker in advance; a numpy function
that lazily imports something else fails inside the sandbox with an ``exception`` error. Runs
are serialised (one worker per :class:`Sandbox`). Long-lived children for code called every
env step (reward programs) are :class:`reference_gen.sandbox.isolated_function.IsolatedFunction`.

Modules: this one (public API, job building); ``results`` (limits and results),
``static`` (static check), ``transport`` (worker process, capped pipes),
``decode`` (reply decoding), ``worker`` (the worker and its children) and
``isolation`` (the OS layer), all in :mod:`reference_gen.sandbox`.

Defaults (:class:`SandboxLimits`): 10 s of CPU, 15 s wall clock, 1 GiB of memory on top of the
interpreter's own footprint, 200 kB of source. A warm sandbox returns a 150-phase program in a
few milliseconds; the first call starts the worker (~0.1-0.3 s).
"""

from __future__ import annotations

import ast
import atexit
import json
import math
import struct
import threading
import time
from typing import Any

import numpy as np

from reference_gen.sandbox import static as _static
from reference_gen.sandbox import worker as _w
from reference_gen.sandbox.decode import _child_timings, _clean_error, _decode, _unwrap
from reference_gen.sandbox.results import (
    FunctionResult,
    ProgramOutput,
    SandboxLimits,
    SandboxResult,
)
from reference_gen.sandbox.transport import _MAX_ARRAY_BYTES, _Worker, _WorkerDied
from reference_gen.validation.report import ProgramError

__all__ = [
    "FunctionResult",
    "IsolationUnavailableError",
    "ProgramOutput",
    "Sandbox",
    "SandboxLimits",
    "SandboxResult",
    "isolation_report",
    "require_isolation",
    "run_function",
    "run_program",
    "set_unsafe_no_isolation",
    "static_check",
]

_REPLY_MARGIN_S = 5.0


_MAX_NAME = 64
_META_MARGIN = 1 << 16
_FUNCTION_REPLY_CAP = 2 * _w.MAX_FUNCTION_REPLY + (1 << 16) + _META_MARGIN
"""What the worker relays for a function job at most (its own cap on the child) plus meta."""


def _trajectory_reply_cap(phases: int) -> int:
    """The same for a trajectory job of ``phases`` samples (the worker's cap on the child)."""
    return (1 << 20) + 8 * 40 * max(1, phases) + 16 + _META_MARGIN


_NO_ISOLATION = (
    "the sandbox cannot isolate LLM-written code on this system ({why}); it is not run "
    "without the OS layer: pass --unsafe-no-isolation to run it anyway (not recommended)"
)


# --------------------------------------------------------------------------- static check


def _static_check(source: Any, max_source_bytes: int) -> tuple[ProgramError | None, ast.AST | None]:
    return _static.check_source(source, max_source_bytes)


_definition_lines = _static.definition_lines


def static_check(
    source: str, *, max_source_bytes: int = SandboxLimits.max_source_bytes
) -> ProgramError | None:
    """Check a program without executing it: size, syntax, imports and forbidden names (see
    :mod:`reference_gen.sandbox.static`; linear in the program's size, bounded in time).

    Args:
        source: The program's Python source.
        max_source_bytes: Largest accepted source (UTF-8 bytes); default 200 000.

    Returns:
        ``None`` when the program may be run, else the first problem (kind ``"syntax"``,
        ``"forbidden_import"`` or ``"forbidden_call"``, with its line).
    """
    return _static_check(source, max_source_bytes)[0]


# --------------------------------------------------------------------------- public API


def _check_phases(phases: Any) -> tuple[np.ndarray | None, ProgramError | None]:
    try:
        arr = np.array(phases, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        return None, ProgramError("sandbox", f"phases must be a 1-D array of floats ({exc})")
    if arr.ndim != 1 or arr.size == 0 or arr.size > _w.MAX_PHASES:
        return None, ProgramError(
            "sandbox",
            f"phases must be a non-empty 1-D array of at most {_w.MAX_PHASES} values, got "
            f"shape {arr.shape}",
        )
    if not np.isfinite(arr).all():
        return None, ProgramError("sandbox", "phases must be finite")
    return arr, None


def _limits_json(limits: SandboxLimits) -> dict[str, float | int]:
    """The limits as the worker's job header carries them."""
    return {
        "cpu_s": float(limits.cpu_s),
        "wall_s": float(limits.wall_s),
        "memory_bytes": int(limits.memory_bytes),
    }


class Sandbox:
    """A warm, reusable sandbox: one worker process serving program runs one at a time.

    The worker starts on the first :meth:`run` (or :meth:`start`) and is restarted
    transparently if it dies or stops answering. Thread-safe: concurrent calls are serialised
    by a lock. Use as a context manager or call :meth:`close`.

    Args:
        limits: Default limits of every run (see :class:`SandboxLimits`).
    """

    def __init__(
        self,
        limits: SandboxLimits = SandboxLimits(),  # noqa: B008  (frozen: immutable)
        *,
        unsafe_no_isolation: bool = False,
        _allow_unguarded: bool = False,
        _simulate_no_seccomp: bool = False,
        _baseline_no_os_layer: bool = False,
    ) -> None:
        self.limits = limits
        self.unsafe_no_isolation = unsafe_no_isolation
        self._flags = tuple(
            flag
            for flag, on in (
                ("--allow-unguarded", _allow_unguarded),
                ("--no-seccomp", _simulate_no_seccomp),
                ("--no-os-layer", _baseline_no_os_layer),  # benchmarks: the cost of the layer
            )
            if on
        )
        self._lock = threading.Lock()
        self._worker: _Worker | None = None
        self._closed = False

    def __enter__(self) -> Sandbox:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def start(self) -> float:
        """Start the worker now if it is not running; returns the start-up time, ms."""
        with self._lock:
            return self._ensure_worker()

    def close(self) -> None:
        """Stop the worker (a later :meth:`run` starts a new one)."""
        with self._lock:
            self._drop_worker(kill=False)

    def _ensure_worker(self) -> float:
        if self._worker is not None and self._worker.alive():
            return 0.0
        self._drop_worker(kill=True)
        t0 = time.perf_counter()
        self._worker = _Worker(self._flags)
        return (time.perf_counter() - t0) * 1e3

    def isolation(self) -> dict[str, Any]:
        """The OS isolation layers every program of this sandbox runs under (starts the
        worker): ``{"layers": [str], "seccomp": bool, "problems": [str], "unsafe": bool}``.

        ``layers`` lists what is active (seccomp allow-list, unprivileged uid, namespaces,
        ...), ``problems`` why a layer is missing; ``unsafe`` is ``True`` when programs would
        run although seccomp is unavailable (``unsafe_no_isolation``).
        """
        with self._lock:
            self._ensure_worker()
            assert self._worker is not None
            info = dict(self._worker.isolation)
        info["unsafe"] = bool(self.unsafe_no_isolation and not info["seccomp"])
        return info

    def _drop_worker(self, kill: bool) -> None:
        worker, self._worker = self._worker, None
        if worker is not None:
            if kill:
                worker.kill()
            else:
                worker.close()

    def run(self, source: str, phases: np.ndarray, *, wheels: bool = False) -> SandboxResult:
        """Execute a trajectory program and sample it at ``phases``.

        Args:
            source: The program's Python source.
            phases: ``(N,)`` phases in [0, 1] to sample at (1 <= N <= 100 000).
            wheels: The robot has wheels: ``wheel_velocities`` is sampled when defined.
                Otherwise it is ignored and ``output.wheel_velocities`` is ``None``.

        Returns:
            A :class:`SandboxResult`; never raises for a bad program.
        """
        return self._run(source, phases, wheels=wheels, limits=self.limits)

    def _run(
        self,
        source: str,
        phases: Any,
        *,
        wheels: bool,
        limits: SandboxLimits,
        _fault: str | None = None,
    ) -> SandboxResult:
        t0 = time.perf_counter()
        timings: dict[str, float] = {"startup": 0.0, "sampling": 0.0}

        def done(output: ProgramOutput | None, error: ProgramError | None) -> SandboxResult:
            timings["total"] = (time.perf_counter() - t0) * 1e3
            return SandboxResult(output, error, timings)

        try:
            arr, error = _check_phases(phases)
            if error is not None:
                return done(None, error)
            assert arr is not None
            error, tree = _static_check(source, limits.max_source_bytes)
            if error is not None:
                return done(None, error)
            def_lines = _definition_lines(tree)
            job = json.dumps(
                {
                    "source": source,
                    "phases": arr.tolist(),
                    "wheels": bool(wheels),
                    "limits": _limits_json(limits),
                    "fault": _fault,
                }
            ).encode()
            job = struct.pack(">Q", len(job)) + job
            with self._lock:
                reply = self._exchange(job, limits, timings, _trajectory_reply_cap(len(arr)))
            if isinstance(reply, ProgramError):
                return done(None, reply)
            output, error = _decode(reply, arr, limits, bool(wheels), def_lines, timings)
            return done(output, error)
        except Exception as exc:  # never raise out of a run
            return done(
                None, ProgramError("sandbox", f"sandbox failure: {type(exc).__name__}: {exc}")
            )

    def run_function(
        self,
        source: str,
        function: str,
        arrays: dict[str, np.ndarray],
        *,
        scalars: dict[str, float | bool] | None = None,
    ) -> FunctionResult:
        """Execute a program and call its ``function(ref)`` once, in the sandbox.

        The program goes through exactly the same checks and restrictions as a trajectory
        program (static check, restricted builtins, math/numpy-only imports, numpy without
        file IO, resource limits, wall-clock kill). ``ref`` is a read-only mapping of the
        ``arrays`` (sent to the child as raw float64 / bool bytes; read-only there) and the
        ``scalars``; the value comes back as JSON and is re-checked here.

        Args:
            source: The program's Python source.
            function: Name of the top-level function to call with ``ref``.
            arrays: Named arrays; bool arrays stay bool, other real arrays become float64.
            scalars: Named finite floats or bools (names must differ from the arrays').

        Returns:
            A :class:`FunctionResult`; never raises for a bad program. A value that is not
            JSON-compatible gives a ``bad_shape`` error, a nan/inf in it ``non_finite``.
        """
        return self._run_function(source, function, arrays, scalars=scalars, limits=self.limits)

    def _run_function(
        self,
        source: str,
        function: str,
        arrays: dict[str, np.ndarray],
        *,
        scalars: dict[str, float | bool] | None,
        limits: SandboxLimits,
        _fault: str | None = None,
    ) -> FunctionResult:
        t0 = time.perf_counter()
        timings: dict[str, float] = {"startup": 0.0, "call": 0.0}

        def done(value: Any, error: ProgramError | None) -> FunctionResult:
            timings["total"] = (time.perf_counter() - t0) * 1e3
            return FunctionResult(value if error is None else None, error, timings)

        try:
            packed = _pack_function_inputs(function, arrays, scalars)
            if isinstance(packed, ProgramError):
                return done(None, packed)
            specs, data, scalar_values = packed
            error, tree = _static_check(source, limits.max_source_bytes)
            if error is not None:
                return done(None, error)
            def_lines = _definition_lines(tree)
            head = json.dumps(
                {
                    "kind": "function",
                    "source": source,
                    "function": function,
                    "arrays": specs,
                    "scalars": scalar_values,
                    "limits": _limits_json(limits),
                    "fault": _fault,
                }
            ).encode()
            job = struct.pack(">Q", len(head)) + head + data
            with self._lock:
                reply = self._exchange(job, limits, timings, _FUNCTION_REPLY_CAP)
            if isinstance(reply, ProgramError):
                return done(None, reply)
            unwrapped = _unwrap(reply, limits, timings)
            if isinstance(unwrapped, ProgramError):
                return done(None, unwrapped)
            header, _ = unwrapped
            _child_timings(header, timings, ("exec", "call"))
            if not header.get("ok"):
                return done(None, _clean_error(header.get("error"), def_lines))
            if "value" not in header:
                return done(None, ProgramError("sandbox", "the sandbox child sent no value"))
            value = header["value"]
            problem = _json_problem(value)
            if problem is not None:
                return done(
                    None,
                    ProgramError(
                        problem[0],
                        f"{function}(ref) returned an unusable value: {problem[1]}",
                        def_lines.get(function),
                        function,
                    ),
                )
            return done(value, None)
        except Exception as exc:  # never raise out of a run
            return done(
                None, ProgramError("sandbox", f"sandbox failure: {type(exc).__name__}: {exc}")
            )

    def _run_unguarded(self, source: str, limits: SandboxLimits | None = None) -> FunctionResult:
        """Test-only: run arbitrary Python in the isolated child with every Python-level guard
        off (no static check, real builtins and imports), to show what the OS layer alone
        refuses. ``value`` is the program's ``RESULT`` (JSON data). Needs
        ``Sandbox(_allow_unguarded=True)``; the worker refuses such jobs otherwise.
        """
        limits = limits or self.limits
        t0 = time.perf_counter()
        timings: dict[str, float] = {"startup": 0.0}
        head = json.dumps(
            {"kind": "unguarded", "source": source, "limits": _limits_json(limits), "fault": None}
        ).encode()
        with self._lock:
            job = struct.pack(">Q", len(head)) + head
            reply = self._exchange(job, limits, timings, _FUNCTION_REPLY_CAP)
        timings["total"] = (time.perf_counter() - t0) * 1e3
        if isinstance(reply, ProgramError):
            return FunctionResult(None, reply, timings)
        unwrapped = _unwrap(reply, limits, timings)
        if isinstance(unwrapped, ProgramError):
            return FunctionResult(None, unwrapped, timings)
        header, _ = unwrapped
        if not header.get("ok"):
            return FunctionResult(None, _clean_error(header.get("error"), {}), timings)
        return FunctionResult(header.get("value"), None, timings)

    def _exchange(
        self, job: bytes, limits: SandboxLimits, timings: dict[str, float], cap: int
    ) -> bytes | ProgramError:
        """Send one job to the worker and wait for its reply (caller holds the lock)."""
        for attempt in range(2):
            try:
                timings["startup"] += self._ensure_worker()
            except Exception as exc:
                self._drop_worker(kill=True)
                return ProgramError(
                    "sandbox", f"could not start the sandbox worker: {type(exc).__name__}: {exc}"
                )
            worker = self._worker
            assert worker is not None
            if not worker.isolation["seccomp"] and not self.unsafe_no_isolation:
                why = "; ".join(worker.isolation["problems"]) or "seccomp unavailable"
                return ProgramError("sandbox", _NO_ISOLATION.format(why=why))
            deadline = time.monotonic() + limits.wall_s + _REPLY_MARGIN_S
            try:
                try:
                    worker.send(job, deadline)
                except _WorkerDied:
                    self._drop_worker(kill=True)
                    if attempt == 0:
                        continue  # a stale worker: retry once with a fresh one
                    raise
                return worker.recv(deadline, cap)
            except _WorkerDied as exc:
                self._drop_worker(kill=True)
                return ProgramError(
                    "sandbox", f"the sandbox worker crashed while running the program: {exc}"
                )
            except TimeoutError:
                self._drop_worker(kill=True)
                return ProgramError(
                    "timeout",
                    f"the program exceeded the wall-clock limit of {limits.wall_s:g} s (the "
                    "sandbox worker stopped answering and was restarted)",
                )
        return ProgramError("sandbox", "the sandbox worker could not run the program")


def _valid_name(name: Any) -> bool:
    return isinstance(name, str) and 0 < len(name) <= _MAX_NAME and name.isprintable()


def _pack_function_inputs(
    function: Any, arrays: Any, scalars: Any
) -> tuple[list[dict[str, Any]], bytes, dict[str, float | bool]] | ProgramError:
    """Validate a function job's inputs: the arrays' specs and raw bytes, and the scalars."""
    if not (_valid_name(function) and function.isidentifier() and not function.startswith("_")):
        return ProgramError(
            "sandbox", f"function must be a public Python identifier, got {function!r}"
        )
    if not isinstance(arrays, dict):
        return ProgramError("sandbox", "arrays must be a dict of name -> numpy array")
    scalars = {} if scalars is None else scalars
    if not isinstance(scalars, dict):
        return ProgramError("sandbox", "scalars must be a dict of name -> float or bool")
    specs: list[dict[str, Any]] = []
    blobs: list[bytes] = []
    offset = 0
    for name, value in arrays.items():
        if not _valid_name(name):
            return ProgramError("sandbox", f"bad array name {name!r}")
        if name in scalars:
            return ProgramError("sandbox", f"{name!r} is both an array and a scalar")
        arr = np.asarray(value)
        if arr.dtype == np.bool_:
            dtype, raw = "b1", np.ascontiguousarray(arr, dtype="|b1").tobytes()
        elif arr.dtype.kind in "iuf":
            dtype, raw = "f8", np.ascontiguousarray(arr, dtype="<f8").tobytes()
        else:
            return ProgramError(
                "sandbox", f"array {name!r} must be real or bool, got dtype {arr.dtype}"
            )
        specs.append(
            {"name": name, "dtype": dtype, "shape": list(arr.shape), "offset": offset}
            | {"nbytes": len(raw)}
        )
        blobs.append(raw)
        offset += len(raw)
        if offset > _MAX_ARRAY_BYTES:
            return ProgramError("sandbox", f"the arrays exceed {_MAX_ARRAY_BYTES >> 20} MiB in all")
    values: dict[str, float | bool] = {}
    for name, value in scalars.items():
        if not _valid_name(name):
            return ProgramError("sandbox", f"bad scalar name {name!r}")
        if isinstance(value, (bool, np.bool_)):
            values[name] = bool(value)
        elif isinstance(value, (int, float, np.integer, np.floating)) and math.isfinite(value):
            values[name] = float(value)
        else:
            return ProgramError(
                "sandbox", f"scalar {name!r} must be a finite float or a bool, got {value!r}"
            )
    return specs, b"".join(blobs), values


def _json_problem(value: Any, depth: int = 0) -> tuple[str, str] | None:
    """Why a decoded value is not plain, finite JSON data (kind, reason), or ``None``."""
    if depth > 64:
        return "bad_shape", "it is nested too deeply"
    if value is None or isinstance(value, (bool, str, int)):
        return None
    if isinstance(value, float):
        return None if math.isfinite(value) else ("non_finite", "it contains nan or inf")
    if isinstance(value, list):
        for v in value:
            problem = _json_problem(v, depth + 1)
            if problem is not None:
                return problem
        return None
    if isinstance(value, dict):
        for k, v in value.items():
            problem = (
                ("bad_shape", "a dict key is not a string")
                if not isinstance(k, str)
                else _json_problem(v, depth + 1)
            )
            if problem is not None:
                return problem
        return None
    return "bad_shape", f"it contains a {type(value).__name__}"


_shared: Sandbox | None = None
_shared_lock = threading.Lock()
_shared_unsafe = False


def _shared_sandbox() -> Sandbox:
    global _shared
    with _shared_lock:
        if _shared is None:
            _shared = Sandbox(unsafe_no_isolation=_shared_unsafe)
            atexit.register(_shared.close)
        return _shared


def set_unsafe_no_isolation(unsafe: bool) -> None:
    """Let the shared sandbox (:func:`run_program`, :func:`run_function`, so
    ``check_program`` and the C5 skill tests) run LLM-written code even where seccomp is
    unavailable (``--unsafe-no-isolation``). Off by default; process-wide."""
    global _shared_unsafe
    with _shared_lock:
        _shared_unsafe = bool(unsafe)
        if _shared is not None:
            _shared.unsafe_no_isolation = _shared_unsafe


def isolation_report() -> dict[str, Any]:
    """The isolation of the shared sandbox (see :meth:`Sandbox.isolation`); never raises:
    a worker that cannot start gives ``{"layers": [], "seccomp": False, "problems": [why]}``."""
    try:
        return _shared_sandbox().isolation()
    except Exception as exc:
        problem = f"the sandbox worker could not start: {type(exc).__name__}: {exc}"
        return {"layers": [], "seccomp": False, "problems": [problem], "unsafe": False}


class IsolationUnavailableError(OSError):
    """This system cannot isolate LLM-written code (no seccomp) and the user did not pass
    ``--unsafe-no-isolation``."""


def require_isolation(unsafe_no_isolation: bool = False) -> None:
    """Raise :class:`IsolationUnavailableError` (one line) unless the shared sandbox has its
    seccomp layer or the caller passed ``unsafe_no_isolation`` (which is then applied, see
    :func:`set_unsafe_no_isolation`). Entry points that will run LLM-written code call this
    first, so a run stops before spending tokens."""
    if unsafe_no_isolation:
        set_unsafe_no_isolation(True)
        return
    info = isolation_report()
    if not info["seccomp"]:
        why = "; ".join(info["problems"]) or "seccomp unavailable"
        raise IsolationUnavailableError(_NO_ISOLATION.format(why=why))


def run_program(
    source: str,
    phases: np.ndarray,
    *,
    limits: SandboxLimits = SandboxLimits(),  # noqa: B008  (frozen: immutable)
    wheels: bool = False,
) -> SandboxResult:
    """Execute a trajectory program in the shared warm sandbox and sample it at ``phases``.

    The shared :class:`Sandbox` is created lazily on the first call and stopped at exit.

    Args:
        source: The program's Python source.
        phases: ``(N,)`` phases in [0, 1] to sample at.
        limits: Limits of this run (default :class:`SandboxLimits`: 10 s CPU, 15 s wall clock,
            1 GiB memory, 200 kB source).
        wheels: The robot has wheels (Go2-W): sample ``wheel_velocities`` when defined.

    Returns:
        A :class:`SandboxResult` with ``output`` or ``error``; never raises, never hangs.
    """
    return _shared_sandbox()._run(source, phases, wheels=wheels, limits=limits)


def run_function(
    source: str,
    function: str,
    arrays: dict[str, np.ndarray],
    *,
    scalars: dict[str, float | bool] | None = None,
    limits: SandboxLimits = SandboxLimits(),  # noqa: B008  (frozen: immutable)
) -> FunctionResult:
    """Call ``function(ref)`` of a program in the shared warm sandbox (see
    :meth:`Sandbox.run_function`); never raises, never hangs.

    Args:
        source: The program's Python source.
        function: Name of the top-level function to call.
        arrays: Named arrays, passed read-only (bool stays bool, other real dtypes float64).
        scalars: Named finite floats or bools.
        limits: Limits of this run (default :class:`SandboxLimits`).

    Returns:
        A :class:`FunctionResult` with a JSON-compatible ``value`` or an ``error``.
    """
    return _shared_sandbox()._run_function(source, function, arrays, scalars=scalars, limits=limits)
