"""Run LLM-written trajectory programs in a separate, resource-limited process.

A trajectory program (DESIGN.md, "Trajectory program") is Python source defining, as functions
of the phase ``phi`` in [0, 1], ``base_position``, ``base_orientation``, ``foot_positions`` or
``joint_positions`` (both may be defined; both are sampled and returned), optionally
``wheel_velocities`` (wheeled robots only), and the constants ``DURATION``, ``CYCLIC`` and
``AERIAL``. :func:`run_program` executes it and samples every function at the given phases;
whatever goes wrong comes back as a :class:`~reference_gen.report.ProgramError` in the
:class:`SandboxResult`, never as an exception, and the call never hangs.

Security model
--------------
The programs come from an LLM; some may be adversarial (by accident or by prompt injection).
Python offers no in-process sandbox, so the layer that must hold is the operating system's;
the Python-level layers are defence in depth and the source of good error messages.

1. **Static check** (:mod:`reference_gen.sandbox_static`, in the caller, nothing executed; one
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
3. **OS isolation** (:mod:`reference_gen.isolation`): a warm worker (``python -I``, a minimal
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
env step (reward programs) are :class:`reference_gen.isolated_function.IsolatedFunction`.

Defaults (:class:`SandboxLimits`): 10 s of CPU, 15 s wall clock, 1 GiB of memory on top of the
interpreter's own footprint, 200 kB of source. A warm sandbox returns a 150-phase program in a
few milliseconds; the first call starts the worker (~0.1-0.3 s).
"""

from __future__ import annotations

import ast
import atexit
import contextlib
import json
import math
import os
import select
import struct
import subprocess
import sys
import threading
import time
import weakref
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from reference_gen import sandbox_static as _static
from reference_gen import sandbox_worker as _w
from reference_gen.report import ERROR_KINDS, ProgramError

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

_WORKER_PATH = Path(_w.__file__).resolve()
_STARTUP_TIMEOUT_S = 30.0
_REPLY_MARGIN_S = 5.0
_FUNCTIONS = (
    "base_position",
    "base_orientation",
    "foot_positions",
    "joint_positions",
    "wheel_velocities",
)
_SHAPES: dict[str, tuple[int, ...]] = {
    "base_position": (3,),
    "base_orientation": (3,),
    "foot_positions": (4, 3),
    "joint_positions": (12,),
    "wheel_velocities": (4,),
}
_MAX_MESSAGE = 4000
_PASSED_ENV = frozenset({"PATH", "LD_LIBRARY_PATH", "TMPDIR", "LANG", "LC_ALL", "SYSTEMROOT"})
_THREAD_VARS = (
    "OPENBLAS_NUM_THREADS",
    "OMP_NUM_THREADS",
    "MKL_NUM_THREADS",
    "NUMEXPR_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
)


@dataclass(frozen=True)
class SandboxLimits:
    """Resource limits of one program run.

    Attributes:
        cpu_s: CPU time the program may use (compiling, loading and sampling), seconds.
            Enforced by a CPU timer that interrupts the program with a time-out error, and by
            ``RLIMIT_CPU`` (rounded up, plus 1-2 s) as a hard backstop. Default 10 s.
        wall_s: Wall-clock limit, seconds; the child is killed after it. Default 15 s.
        memory_bytes: Address space the program may add to the child's own (the interpreter
            with numpy, ~100-200 MiB, comes on top): the child's ``RLIMIT_AS`` is its size at
            start plus this. Default 1 GiB.
        max_source_bytes: Largest accepted program source, bytes (UTF-8). Default 200 000.
    """

    cpu_s: float = 10.0
    wall_s: float = 15.0
    memory_bytes: int = 1 << 30
    max_source_bytes: int = 200_000

    def __post_init__(self) -> None:
        for name in ("cpu_s", "wall_s", "memory_bytes", "max_source_bytes"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"SandboxLimits.{name} must be a positive number, got {value!r}")


@dataclass(frozen=True)
class ProgramOutput:
    """A trajectory program sampled at ``N`` phases (all arrays float64, all values finite).

    Attributes:
        phases: ``(N,)`` the phases the program was sampled at.
        base_position: ``(N, 3)`` world-frame base position, m.
        base_orientation: ``(N, 3)`` roll, pitch, yaw, rad.
        foot_positions: ``(N, 4, 3)`` feet FL, FR, RL, RR in the base frame, m, or ``None``.
        joint_positions: ``(N, 12)`` joint angles, rad, or ``None``. At least one of the two is
            set; when the program defines both, both are returned.
        wheel_velocities: ``(N, 4)`` rad/s, or ``None`` (not defined, or ``wheels=False``).
        duration: ``DURATION``, seconds, in (0, 60].
        cyclic: ``CYCLIC``.
        aerial: ``AERIAL``.
    """

    phases: np.ndarray
    base_position: np.ndarray
    base_orientation: np.ndarray
    foot_positions: np.ndarray | None
    joint_positions: np.ndarray | None
    wheel_velocities: np.ndarray | None
    duration: float
    cyclic: bool
    aerial: bool


@dataclass
class SandboxResult:
    """Outcome of one program run: ``output`` on success, else ``error``.

    ``timings_ms`` holds wall times in milliseconds: ``startup`` (starting the worker, 0 when
    warm), ``exec`` (loading the program, in the child), ``sampling`` (calling its functions,
    in the child), ``child`` (fork to reap) and ``total`` (the whole call); the in-child ones
    are missing when the run failed early.
    """

    output: ProgramOutput | None
    error: ProgramError | None
    timings_ms: dict[str, float] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """``True`` when the program ran and every output passed the checks."""
        return self.error is None and self.output is not None


@dataclass
class FunctionResult:
    """Outcome of one :meth:`Sandbox.run_function` call: ``value`` on success, else ``error``.

    ``value`` is plain JSON data (``None``, bools, ints, finite floats, strings, lists and
    dicts with string keys). ``timings_ms`` holds ``startup``, ``exec`` (loading the program),
    ``call`` (calling the function), ``child`` and ``total``, as in :class:`SandboxResult`.
    """

    value: Any
    error: ProgramError | None
    timings_ms: dict[str, float] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """``True`` when the function ran and returned a JSON-compatible value."""
        return self.error is None


_MAX_NAME = 64
_MAX_ARRAY_BYTES = 256 << 20
_MAX_REPLY = 2 * _MAX_ARRAY_BYTES + (1 << 24)
"""Largest reply the caller accepts from the worker, bytes (the worker caps the child's)."""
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
    :mod:`reference_gen.sandbox_static`; linear in the program's size, bounded in time).

    Args:
        source: The program's Python source.
        max_source_bytes: Largest accepted source (UTF-8 bytes); default 200 000.

    Returns:
        ``None`` when the program may be run, else the first problem (kind ``"syntax"``,
        ``"forbidden_import"`` or ``"forbidden_call"``, with its line).
    """
    return _static_check(source, max_source_bytes)[0]


# --------------------------------------------------------------------------- worker handle


class _WorkerDied(Exception):
    pass


class _Worker:
    """The warm worker process and its pipes."""

    def __init__(self, flags: tuple[str, ...] = ()) -> None:
        # A minimal environment: no API keys or other secrets of the caller reach the program;
        # one BLAS thread, so that fork() in the worker is safe.
        env = {k: v for k, v in os.environ.items() if k in _PASSED_ENV}
        env.update({var: "1" for var in _THREAD_VARS})
        env.setdefault("LC_ALL", "C.UTF-8")
        self.proc = subprocess.Popen(
            [sys.executable, "-I", str(_WORKER_PATH), *flags],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            env=env,
            close_fds=True,
            start_new_session=True,
        )
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self.wfd = self.proc.stdin.fileno()
        self.rfd = self.proc.stdout.fileno()
        os.set_blocking(self.wfd, False)
        os.set_blocking(self.rfd, False)
        self._buf = bytearray()
        self._finalizer = weakref.finalize(self, _stop_process, self.proc)
        try:
            greeting = json.loads(self.recv(time.monotonic() + _STARTUP_TIMEOUT_S))
            if not isinstance(greeting, dict) or greeting.get("ready") is not True:
                raise _WorkerDied("unexpected greeting from the worker")
            iso = greeting.get("isolation")
            self.isolation: dict[str, Any] = _clean_isolation(iso)
        except BaseException:
            self.kill()
            raise

    def alive(self) -> bool:
        return self.proc.poll() is None

    def send(self, payload: bytes, deadline: float) -> None:
        view = memoryview(struct.pack(">Q", len(payload)) + payload)
        while view:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise TimeoutError("the sandbox worker does not read its input")
            _, ready, _ = select.select([], [self.wfd], [], remaining)
            if not ready:
                continue
            try:
                n = os.write(self.wfd, view)
            except BlockingIOError:
                continue
            except (BrokenPipeError, OSError) as exc:
                raise _WorkerDied(f"the sandbox worker is gone ({exc})") from exc
            view = view[n:]

    def _fill(self, need: int, deadline: float) -> None:
        while len(self._buf) < need:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise TimeoutError("the sandbox worker did not answer in time")
            ready, _, _ = select.select([self.rfd], [], [], remaining)
            if not ready:
                continue
            try:
                data = os.read(self.rfd, 1 << 20)
            except BlockingIOError:
                continue
            except OSError as exc:
                raise _WorkerDied(f"the sandbox worker is gone ({exc})") from exc
            if not data:
                raise _WorkerDied("the sandbox worker exited")
            self._buf += data

    def recv(self, deadline: float, cap: int = _MAX_REPLY) -> bytes:
        """The next message; one declared longer than ``cap`` is an error, not an allocation."""
        self._fill(8, deadline)
        (n,) = struct.unpack(">Q", self._buf[:8])
        if n > cap:
            raise _WorkerDied(f"the sandbox worker declared a reply of {n} bytes (cap {cap})")
        self._fill(8 + n, deadline)
        payload = bytes(self._buf[8 : 8 + n])
        del self._buf[: 8 + n]
        return payload

    def close(self) -> None:
        """Ask the worker to exit (it does on end of input), killing it if it lingers."""
        self._finalizer()

    def kill(self) -> None:
        with contextlib.suppress(OSError):
            self.proc.kill()
        self._finalizer()


def _clean_isolation(raw: Any) -> dict[str, Any]:
    """The worker's isolation report as ``{"layers": [str], "seccomp": bool, "problems":
    [str]}``."""
    raw = raw if isinstance(raw, dict) else {}

    def strings(v: Any) -> list[str]:
        return [str(x)[:200] for x in v[:32]] if isinstance(v, list) else []

    return {
        "layers": strings(raw.get("layers")),
        "seccomp": raw.get("seccomp") is True,
        "problems": strings(raw.get("problems")),
    }


def _stop_process(proc: subprocess.Popen[bytes]) -> None:
    """Close the worker's input, wait briefly, kill it if needed, reap it and close its pipes."""
    with contextlib.suppress(OSError):
        proc.stdin.close()  # type: ignore[union-attr]
    try:
        proc.wait(timeout=1.0)
    except subprocess.TimeoutExpired:
        with contextlib.suppress(OSError):
            proc.kill()
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(timeout=5.0)
    with contextlib.suppress(OSError):
        proc.stdout.close()  # type: ignore[union-attr]


# --------------------------------------------------------------------------- decoding


def _clean_error(raw: Any, def_lines: dict[str, int]) -> ProgramError:
    if not isinstance(raw, dict):
        return ProgramError("sandbox", "the sandbox child sent a malformed error")
    kind = raw.get("kind")
    if kind not in ERROR_KINDS:
        kind = "sandbox"
    message = raw.get("message")
    message = str(message)[:_MAX_MESSAGE] if isinstance(message, str) else "unknown error"
    line = raw.get("line")
    line = line if isinstance(line, int) and not isinstance(line, bool) and line > 0 else None
    function = raw.get("function")
    function = function if isinstance(function, str) and len(function) <= 64 else None
    if line is None and function in def_lines and kind in ("bad_constant", "bad_shape"):
        line = def_lines[function]
    return ProgramError(kind, message, line, function)


def _signal_name(signum: int) -> str:
    import signal

    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def _unwrap(
    reply: bytes, limits: SandboxLimits, timings: dict[str, float]
) -> tuple[dict[str, Any], bytes] | ProgramError:
    """The child's header and data from a worker reply, or how the child failed."""
    import signal

    data = b""
    try:
        (mlen,) = struct.unpack(">Q", reply[:8])
        meta = json.loads(reply[8 : 8 + mlen])
        blob = reply[8 + mlen :]
    except (struct.error, ValueError) as exc:
        return ProgramError("sandbox", f"malformed reply from the sandbox worker ({exc})")
    if not isinstance(meta, dict):
        return ProgramError("sandbox", "malformed reply from the sandbox worker")
    if "worker_error" in meta or "fork_error" in meta:
        what = meta.get("worker_error") or meta.get("fork_error")
        return ProgramError("sandbox", f"the sandbox worker failed: {what}")
    for key in ("fork_ms", "child_ms"):
        if isinstance(meta.get(key), (int, float)):
            timings[key.removesuffix("_ms")] = float(meta[key])
    cpu = meta.get("cpu_s") if isinstance(meta.get("cpu_s"), (int, float)) else 0.0
    if meta.get("wall_timeout"):
        return ProgramError(
            "timeout",
            f"the program exceeded the wall-clock limit of {limits.wall_s:g} s and was killed "
            f"(it had used {cpu:.2f} s of CPU); make it cheaper: no unbounded loops, "
            "closed-form functions of phi",
        )
    if meta.get("too_big"):
        return ProgramError("sandbox", "the program's output was unexpectedly large")

    header: Any = None
    if blob:
        try:
            (hlen,) = struct.unpack(">Q", blob[:8])
            header = json.loads(blob[8 : 8 + hlen], parse_constant=_refuse_constant)
            data = blob[8 + hlen :]
        except (struct.error, ValueError, UnicodeDecodeError):
            header = None
    if not isinstance(header, dict):
        sig = meta.get("signal")
        code = meta.get("exit")
        if isinstance(sig, int) and (
            sig == signal.SIGXCPU or (sig == signal.SIGKILL and cpu >= 0.9 * limits.cpu_s)
        ):
            return ProgramError(
                "timeout",
                f"the program exceeded the CPU-time limit of {limits.cpu_s:g} s and was killed; "
                "make it cheaper: no unbounded loops, closed-form functions of phi",
            )
        if cpu >= 0.9 * limits.cpu_s:
            return ProgramError(
                "timeout", f"the program exceeded the CPU-time limit of {limits.cpu_s:g} s"
            )
        rss = meta.get("maxrss_kb")
        if (
            isinstance(sig, int)
            and isinstance(rss, int)
            and rss * 1024 >= 0.5 * limits.memory_bytes
            and sig in (signal.SIGSEGV, signal.SIGABRT, signal.SIGBUS, signal.SIGKILL)
        ):
            return ProgramError(
                "memory",
                f"the program's process died ({_signal_name(sig)}) after using "
                f"{rss / 1024:.0f} MiB; it most likely exceeded the memory limit of "
                f"{limits.memory_bytes / (1 << 20):.0f} MiB; do not build huge arrays or lists",
            )
        if isinstance(sig, int):
            return ProgramError(
                "sandbox",
                f"the program's process crashed ({_signal_name(sig)}) before returning results; "
                "this can happen when native code (numpy) hits the memory limit of "
                f"{limits.memory_bytes / (1 << 20):.0f} MiB or is given invalid input",
            )
        if code == _w.isolation.EXIT_ISOLATION_FAILED:
            return ProgramError(
                "sandbox", "the sandbox child could not set up its isolation; nothing was run"
            )
        return ProgramError(
            "sandbox",
            f"the program's process exited (code {code}) without returning results",
        )

    return header, data


def _refuse_constant(name: str) -> Any:
    raise ValueError(f"{name} is not allowed in the sandbox's replies")


def _child_timings(
    header: dict[str, Any], timings: dict[str, float], keys: tuple[str, ...]
) -> None:
    t = header.get("timings")
    if isinstance(t, dict):
        for k in keys:
            if isinstance(t.get(k), (int, float)) and not isinstance(t.get(k), bool):
                timings[k] = float(t[k])


def _decode(
    reply: bytes,
    phases: np.ndarray,
    limits: SandboxLimits,
    wheels: bool,
    def_lines: dict[str, int],
    timings: dict[str, float],
) -> tuple[ProgramOutput | None, ProgramError | None]:
    unwrapped = _unwrap(reply, limits, timings)
    if isinstance(unwrapped, ProgramError):
        return None, unwrapped
    header, data = unwrapped
    _child_timings(header, timings, ("exec", "sampling"))
    if not header.get("ok"):
        return None, _clean_error(header.get("error"), def_lines)

    # constants
    c = header.get("constants")
    if not isinstance(c, dict):
        return None, ProgramError("sandbox", "the sandbox child sent no constants")
    duration, cyclic, aerial = c.get("DURATION"), c.get("CYCLIC"), c.get("AERIAL")
    if (
        not isinstance(duration, (int, float))
        or isinstance(duration, bool)
        or not math.isfinite(duration)
        or not 0.0 < duration <= 60.0
    ):
        return None, ProgramError(
            "bad_constant",
            f"DURATION must be a positive number of seconds, at most 60, got {duration!r}",
            def_lines.get("DURATION"),
            "DURATION",
        )
    for name, value in (("CYCLIC", cyclic), ("AERIAL", aerial)):
        if not isinstance(value, bool):
            return None, ProgramError(
                "bad_constant",
                f"{name} must be True or False, got {value!r}",
                def_lines.get(name),
                name,
            )

    # arrays
    n = len(phases)
    arrays: dict[str, np.ndarray] = {}
    specs = header.get("arrays")
    if not isinstance(specs, list):
        return None, ProgramError("sandbox", "the sandbox child sent no arrays")
    for spec in specs:
        if not isinstance(spec, dict) or spec.get("name") not in _SHAPES:
            return None, ProgramError("sandbox", "the sandbox child sent a malformed array")
        name = spec["name"]
        expected = (n, *_SHAPES[name])
        offset, nbytes, shape = spec.get("offset"), spec.get("nbytes"), spec.get("shape")
        if (
            not isinstance(offset, int)
            or not isinstance(nbytes, int)
            or offset < 0
            or nbytes != 8 * math.prod(expected)
            or offset + nbytes > len(data)
        ):
            return None, ProgramError("sandbox", f"the sandbox child sent a malformed {name}")
        if not isinstance(shape, list) or tuple(shape) != expected:
            return None, ProgramError(
                "bad_shape",
                f"{name} has shape {shape}, expected {list(expected)}",
                def_lines.get(name),
                name,
            )
        arr = np.frombuffer(data, dtype="<f8", count=nbytes // 8, offset=offset)
        arr = arr.astype(np.float64).reshape(expected)
        finite = np.isfinite(arr).reshape(n, -1).all(axis=1)
        if not finite.all():
            i = int(np.argmin(finite))
            return None, ProgramError(
                "non_finite",
                f"{name}(phi) returned a non-finite value (nan or inf) at "
                f"phi={float(phases[i]):.4g} (sample {i})",
                def_lines.get(name),
                name,
            )
        arrays[name] = arr
    for name in ("base_position", "base_orientation"):
        if name not in arrays:
            return None, ProgramError("sandbox", f"the sandbox child sent no {name}")
    if "foot_positions" not in arrays and "joint_positions" not in arrays:
        return None, ProgramError("sandbox", "the sandbox child sent no foot or joint positions")
    return ProgramOutput(
        phases=phases.copy(),
        base_position=arrays["base_position"],
        base_orientation=arrays["base_orientation"],
        foot_positions=arrays.get("foot_positions"),
        joint_positions=arrays.get("joint_positions"),
        wheel_velocities=arrays.get("wheel_velocities") if wheels else None,
        duration=float(duration),
        cyclic=cyclic,
        aerial=aerial,
    ), None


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
        limits: SandboxLimits = SandboxLimits(),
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
    limits: SandboxLimits = SandboxLimits(),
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
    limits: SandboxLimits = SandboxLimits(),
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
