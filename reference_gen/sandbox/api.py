"""The sandbox's public API: :class:`Sandbox`, :func:`run_program`, :func:`run_function`.

A :class:`Sandbox` is a warm worker process (:mod:`.transport`) serving one job at a time;
:func:`run_program` and :func:`run_function` use one shared sandbox. Every job goes the same
way (:meth:`Sandbox._submit`): the static check in this process (:mod:`.static`), the job's
header and data to the worker (:mod:`.framing`), the worker's reply decoded and re-checked
(:mod:`.decode`). The security model is described in :mod:`reference_gen.sandbox`.

Defaults (:class:`SandboxLimits`): 10 s of CPU, 15 s wall clock, 1 GiB of memory on top of the
interpreter's own footprint, 200 kB of source. A warm sandbox returns a 150-phase program in a
few milliseconds; the first call starts the worker (~0.1-0.3 s).
"""

from __future__ import annotations

import atexit
import sys
import threading
import time
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np

from reference_gen.sandbox import decode, framing, inputs, policy, static
from reference_gen.sandbox.policy import SandboxLimits
from reference_gen.sandbox.results import FunctionResult, ProgramError, SandboxResult
from reference_gen.sandbox.transport import _Worker, _WorkerDied

__all__ = [
    "IsolationUnavailableError",
    "Sandbox",
    "isolation_report",
    "missing_layers",
    "process_unsafe_no_isolation",
    "require_isolation",
    "run_function",
    "run_program",
    "set_unsafe_no_isolation",
    "static_check",
    "unsafe_warning",
]

_REPLY_MARGIN_S = 5.0

NO_ISOLATION = (
    "the sandbox cannot isolate LLM-written code on this system ({why}); it is not run "
    "without the OS layer: pass --unsafe-no-isolation (in Python: unsafe_no_isolation=True) "
    "to run it anyway (not recommended)"
)
"""Why LLM-written code is refused where seccomp is unavailable (``why``: the problems); it
names the opt-in of the command line and of the Python API."""

_Result = TypeVar("_Result", SandboxResult, FunctionResult)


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
    return static.check_source(source, max_source_bytes)[0]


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
        def job(timings: dict[str, float]) -> tuple[Any, ProgramError | None]:
            arr, error = inputs.check_phases(phases)
            if error is not None:
                return None, error
            assert arr is not None
            head = {"kind": "trajectory", "phases": arr.tolist(), "wheels": bool(wheels)}
            cap = policy.trajectory_reply_cap(len(arr))
            reply = self._submit(
                source, head, b"", limits, timings, cap, ("exec", "sampling"), _fault
            )
            if isinstance(reply, ProgramError):
                return None, reply
            header, data, def_lines = reply
            return decode.trajectory_output(header, data, arr, bool(wheels), def_lines)

        return _timed(SandboxResult, {"startup": 0.0, "sampling": 0.0}, job)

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
        file IO, resource limits, wall-clock kill), except that a class may define
        ``__init__`` and ``__call__`` (:data:`~reference_gen.sandbox.policy.CLASS_METHOD_NAMES`)
        and that it may change attributes only of what it made itself. ``ref`` is a read-only
        mapping of the ``arrays`` (sent to the child as raw float64 / bool bytes; read-only
        there) and the ``scalars``; the value comes back as JSON and is re-checked here.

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
        def job(timings: dict[str, float]) -> tuple[Any, ProgramError | None]:
            packed = inputs.pack_function_inputs(function, arrays, scalars)
            if isinstance(packed, ProgramError):
                return None, packed
            specs, data, scalar_values = packed
            head = {"kind": "function", "function": function, "arrays": specs}
            head["scalars"] = scalar_values
            cap = policy.FUNCTION_REPLY_CAP
            keys = ("exec", "top_level", "call")
            reply = self._submit(source, head, data, limits, timings, cap, keys, _fault)
            if isinstance(reply, ProgramError):
                return None, reply
            header, _, def_lines = reply
            return decode.function_value(header, function, def_lines)

        return _timed(FunctionResult, {"startup": 0.0, "call": 0.0}, job)

    def _run_unguarded(self, source: str, limits: SandboxLimits | None = None) -> FunctionResult:
        """Test-only: run arbitrary Python in the isolated child with every Python-level guard
        off (no static check, real builtins and imports), to show what the OS layer alone
        refuses. ``value`` is the program's ``RESULT`` (JSON data). Needs
        ``Sandbox(_allow_unguarded=True)``; the worker refuses such jobs otherwise.
        """
        limits = limits or self.limits

        def job(timings: dict[str, float]) -> tuple[Any, ProgramError | None]:
            cap = policy.FUNCTION_REPLY_CAP
            reply = self._submit(
                source, {"kind": "unguarded"}, b"", limits, timings, cap, (), None, checked=False
            )
            if isinstance(reply, ProgramError):
                return None, reply
            return reply[0].get("value"), None

        return _timed(FunctionResult, {"startup": 0.0}, job)

    def _submit(
        self,
        source: str,
        head: dict[str, Any],
        data: bytes,
        limits: SandboxLimits,
        timings: dict[str, float],
        cap: int,
        child_timings: tuple[str, ...],
        fault: str | None,
        *,
        checked: bool = True,
    ) -> tuple[dict[str, Any], bytes, dict[str, int]] | ProgramError:
        """The one path of every job: the static check (unless ``checked`` is off: test-only
        unguarded jobs), the job to the worker, its reply unwrapped. Returns the child's
        successful header, its array bytes and the program's definition lines, or the error.
        """
        def_lines: dict[str, int] = {}
        if checked:
            function = head.get("kind") == "function"
            methods = policy.CLASS_METHOD_NAMES if function else frozenset()
            error, tree = static.check_source(source, limits.max_source_bytes, methods=methods)
            if error is not None:
                return error
            def_lines = static.definition_lines(tree)
        job = {**head, "source": source, "limits": inputs.limits_json(limits), "fault": fault}
        with self._lock:
            reply = self._exchange(framing.with_arrays(job, data), limits, timings, cap)
        if isinstance(reply, ProgramError):
            return reply
        unwrapped = decode.unwrap(reply, limits, timings)
        if isinstance(unwrapped, ProgramError):
            return unwrapped
        header, body = unwrapped
        decode.child_timings(header, timings, child_timings)
        if not header.get("ok"):
            return decode.clean_error(header.get("error"), def_lines)
        return header, body, def_lines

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
                return ProgramError("sandbox", NO_ISOLATION.format(why=why))
            deadline = time.monotonic() + limits.wall_s + _REPLY_MARGIN_S
            try:
                try:
                    worker.send(job, deadline)
                except _WorkerDied:
                    self._drop_worker(kill=True)
                    if attempt == 0:
                        continue  # a stale worker: retry once with a fresh one
                    raise
                return worker.recv(deadline, policy.relayed_cap(cap))
            except _WorkerDied as exc:
                self._drop_worker(kill=True)
                return ProgramError(
                    "sandbox", f"the sandbox worker crashed while running the program: {exc}"
                )
            except TimeoutError:
                self._drop_worker(kill=True)
                detail = " (the sandbox worker stopped answering and was restarted)"
                return ProgramError("timeout", policy.wall_limit_message(limits.wall_s, detail))
        return ProgramError("sandbox", "the sandbox worker could not run the program")


def _timed(
    result: type[_Result],
    timings: dict[str, float],
    job: Callable[[dict[str, float]], tuple[Any, ProgramError | None]],
) -> _Result:
    """Run ``job`` and wrap what it returns (or how it failed) with the total time; never
    raises out of a run."""
    t0 = time.perf_counter()
    try:
        value, error = job(timings)
    except Exception as exc:
        value, error = (
            None,
            ProgramError("sandbox", f"sandbox failure: {type(exc).__name__}: {exc}"),
        )
    timings["total"] = (time.perf_counter() - t0) * 1e3
    return result(value if error is None else None, error, timings)


_shared: Sandbox | None = None
_shared_lock = threading.Lock()
_shared_unsafe = False
_warned = False
"""The warning of a run without seccomp was printed (reset when isolation is required again)."""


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
    global _shared_unsafe, _warned
    with _shared_lock:
        _shared_unsafe = bool(unsafe)
        _warned = _warned and _shared_unsafe
        if _shared is not None:
            _shared.unsafe_no_isolation = _shared_unsafe


def process_unsafe_no_isolation() -> bool:
    """Whether this process lets LLM-written code run without seccomp (the last
    :func:`set_unsafe_no_isolation` / :func:`require_isolation`); ``False`` by default."""
    return _shared_unsafe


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


def missing_layers(info: dict[str, Any]) -> list[str]:
    """The kernel layers an isolation report (:func:`isolation_report`) lacks, short names."""
    layers = " ".join(info.get("layers", []))
    wanted = [
        ("seccomp allow-list", "seccomp"),
        ("namespaces", "namespace"),
        ("empty root", "empty read-only root"),
        ("no_new_privs", "no_new_privs"),
    ]
    return [name for name, marker in wanted if marker not in layers]


def unsafe_warning(info: dict[str, Any]) -> str:
    """The one line :func:`require_isolation` prints when LLM-written code runs without
    seccomp: what is missing and why."""
    why = "; ".join(info.get("problems", [])) or "seccomp unavailable"
    return (
        "warning: LLM-written code runs without the sandbox's kernel layer "
        f"(--unsafe-no-isolation; {why}): missing {', '.join(missing_layers(info))}; only the "
        "Python-level guards and resource limits confine it"
    )


def require_isolation(unsafe_no_isolation: bool = False, *, warning: str | None = None) -> None:
    """Raise :class:`IsolationUnavailableError` (one line) unless the shared sandbox has its
    seccomp layer or the caller passed ``unsafe_no_isolation``. Either way the choice is
    applied (:func:`set_unsafe_no_isolation`): a run without it resets what an earlier run
    with it set, so one ``--unsafe-no-isolation`` run does not leave the process unisolated.
    Entry points that will run LLM-written code call this first, so a run stops before
    spending tokens.

    With ``unsafe_no_isolation`` where seccomp is missing, one line goes to stderr
    (``warning``, default :func:`unsafe_warning`), once until isolation is required again.
    """
    global _warned
    set_unsafe_no_isolation(unsafe_no_isolation)
    info = isolation_report()
    if info["seccomp"]:
        return
    if not unsafe_no_isolation:
        why = "; ".join(info["problems"]) or "seccomp unavailable"
        raise IsolationUnavailableError(NO_ISOLATION.format(why=why))
    with _shared_lock:
        if _warned:
            return
        _warned = True
    print(warning or unsafe_warning(info), file=sys.stderr, flush=True)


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
