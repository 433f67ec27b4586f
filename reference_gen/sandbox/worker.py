"""Warm worker process of the trajectory-program sandbox (see :mod:`reference_gen.sandbox`).

Run as a script by :class:`reference_gen.sandbox.Sandbox` (``python -I worker.py``); it
imports numpy once, sets up its namespaces and probes the OS isolation
(:mod:`reference_gen.sandbox.isolation`), then serves jobs read from its stdin. For every job it
``fork()``\\ s a fresh child which applies the isolation (empty root, resource limits, no
capabilities, an unprivileged uid, the seccomp allow-list; no file descriptors but its pipes),
then, with restricted builtins and a numpy proxy without file IO, executes the program,
samples it at the requested phases and sends the arrays back. The worker enforces the
wall-clock limit, kills and reaps the child (and its process group), and relays the child's
reply to the parent.

Nothing here is pickled: jobs and replies are JSON headers followed by raw float64 bytes, so
whatever the program manages to do inside the child, the parent only ever decodes JSON and
numbers.

Wire format (every message): 8-byte big-endian length, then the payload.

- parent -> worker: ``[8-byte job length][job JSON][data bytes]``. A trajectory-program job
  is ``{"source", "phases", "wheels", "limits": {...}, "fault"}`` with no data; a function job
  (:meth:`reference_gen.sandbox.Sandbox.run_function`) is ``{"kind": "function", "source",
  "function", "arrays": [{"name", "dtype", "shape", "offset", "nbytes"}...], "scalars",
  "limits", "fault"}`` followed by the arrays' raw little-endian float64 / bool bytes.
- worker -> parent: ``[8-byte meta length][meta JSON][child blob]``; the meta says how the
  child ended (exit code, signal, CPU seconds, wall-clock time-out) and the blob is the child's
  reply, ``[8-byte header length][header JSON][array bytes]`` (a function job's reply has no
  array bytes: its value is in the header JSON).

This module imports only the standard library at import time (numpy is imported in
:func:`main`), so :mod:`reference_gen.sandbox` can import its tables of allowed names.
"""

from __future__ import annotations

import contextlib
import json
import math
import opcode
import os
import select
import signal
import struct
import sys
import time
import types
import warnings
from typing import Any

if __package__:  # imported by reference_gen.sandbox
    from reference_gen.sandbox import isolation
else:  # run as ``python -I worker.py``: no package (no reference_gen/__init__, no
    # MuJoCo) and no script directory on sys.path, so load the sibling module by its path
    import importlib.util

    _spec = importlib.util.spec_from_file_location(
        "_sandbox_isolation",
        os.path.join(os.path.dirname(os.path.abspath(__file__)), "isolation.py"),
    )
    assert _spec is not None and _spec.loader is not None
    isolation = importlib.util.module_from_spec(_spec)
    sys.modules[_spec.name] = isolation
    _spec.loader.exec_module(isolation)

PROGRAM_FILENAME = "<trajectory_program>"
"""Filename the program is compiled under (it appears in tracebacks)."""

ALLOWED_MODULES: frozenset[str] = frozenset({"math", "numpy"})
"""Top-level modules a trajectory program may import."""

ALLOWED_NUMPY_SUBMODULES: frozenset[str] = frozenset(
    {
        "linalg",
        "fft",
        "random",
        "polynomial",
        "polynomial.polynomial",
        "polynomial.chebyshev",
        "polynomial.legendre",
        "polynomial.hermite",
        "polynomial.hermite_e",
        "polynomial.laguerre",
        "emath",
        "exceptions",
        "dtypes",
    }
)
"""numpy submodules (relative to ``numpy``) a program may use; every other one is refused."""

NUMPY_IO_NAMES: frozenset[str] = frozenset(
    {
        "load",
        "save",
        "savez",
        "savez_compressed",
        "loadtxt",
        "savetxt",
        "genfromtxt",
        "fromfile",
        "fromregex",
        "tofile",
        "memmap",
        "DataSource",
        "recfromtxt",
        "recfromcsv",
        "open_memmap",
        "dump",
        "dumps",
        "load_library",
    }
)
"""numpy names that read or write files (refused: programs have no file access)."""

NUMPY_REFUSED_NAMES: frozenset[str] = frozenset(
    {
        "lib",
        "ctypeslib",
        "f2py",
        "distutils",
        "testing",
        "test",
        "ma",
        "rec",
        "char",
        "strings",
        "core",
        "matlib",
        "typing",
        "show_config",
        "show_runtime",
        "info",
        "source",
        "lookfor",
        "get_include",
    }
)
"""Other numpy names that are not math and are refused."""

FORBIDDEN_NAMES: dict[str, str] = {
    "eval": "eval() is not available: write the computation directly",
    "exec": "exec() is not available: write the computation directly",
    "compile": "compile() is not available",
    "open": "open() is not available: trajectory programs have no file access",
    "input": "input() is not available: trajectory programs cannot read input",
    "breakpoint": "breakpoint() is not available",
    "globals": "globals() is not available",
    "locals": "locals() is not available",
    "vars": "vars() is not available",
    "setattr": "setattr() is not available",
    "delattr": "delattr() is not available",
    "__import__": "__import__() is not available: use `import math` / `import numpy as np`",
    "exit": "exit() is not available",
    "quit": "quit() is not available",
    "help": "help() is not available",
    "memoryview": "memoryview() is not available",
}
"""Builtin names a program may not use, with the reason given back to it."""

FORBIDDEN_ATTRIBUTE_PREFIXES: tuple[str, ...] = ("_", "f_", "tb_", "gi_", "cr_", "ag_", "co_")
FORBIDDEN_ATTRIBUTES: frozenset[str] = frozenset(
    {"mro", "ctypes", "cffi", "tofile", "dump", "dumps", "func_globals", "func_code"}
)

_SAFE_BUILTIN_NAMES: tuple[str, ...] = (
    "abs",
    "all",
    "any",
    "bin",
    "bool",
    "callable",
    "chr",
    "classmethod",
    "complex",
    "dict",
    "divmod",
    "enumerate",
    "filter",
    "float",
    "format",
    "frozenset",
    "hash",
    "hex",
    "int",
    "isinstance",
    "issubclass",
    "iter",
    "len",
    "list",
    "map",
    "max",
    "min",
    "next",
    "oct",
    "ord",
    "pow",
    "property",
    "range",
    "repr",
    "reversed",
    "round",
    "set",
    "slice",
    "sorted",
    "staticmethod",
    "str",
    "sum",
    "tuple",
    "zip",
    "__build_class__",
    # exceptions
    "ArithmeticError",
    "AssertionError",
    "AttributeError",
    "Exception",
    "FloatingPointError",
    "IndexError",
    "KeyError",
    "LookupError",
    "NameError",
    "NotImplementedError",
    "OverflowError",
    "RecursionError",
    "RuntimeError",
    "StopIteration",
    "TypeError",
    "ValueError",
    "ZeroDivisionError",
    "NotImplemented",
    "Ellipsis",
)
"""The builtins a program sees (plus ``print``, a no-op, and a ``getattr``/``hasattr`` that
refuse private and frame attributes)."""

MAX_PHASES = 100_000
MAX_FUNCTION_REPLY = 1 << 20
"""Largest JSON a function job's value may take, bytes."""
_ARRAY_DTYPES = {"f8": "<f8", "b1": "|b1"}
_CHILD_FD = isolation.WRITE_FD


def forbidden_attribute(name: str) -> str | None:
    """Why attribute ``name`` is off limits to programs, or ``None`` if it may be used."""
    if name.startswith(FORBIDDEN_ATTRIBUTE_PREFIXES) or name in FORBIDDEN_ATTRIBUTES:
        return (
            f"access to attribute {name!r} is not allowed (attributes starting with '_', "
            "interpreter internals such as frames and code objects, and file IO methods are "
            "off limits to trajectory programs)"
        )
    return None


def forbidden_numpy_name(path: str) -> str | None:
    """Why ``numpy.<path>`` (dotted, relative to numpy) is refused, or ``None``."""
    parts = path.split(".")
    for i, part in enumerate(parts):  # linear: the prefix is joined only for the message
        if part in NUMPY_IO_NAMES:
            sub = ".".join(parts[: i + 1])
            return f"numpy.{sub} is not available: trajectory programs have no file access"
        if part in NUMPY_REFUSED_NAMES or part.startswith("_"):
            sub = ".".join(parts[: i + 1])
            return (
                f"numpy.{sub} is not available in the sandbox; use numpy's math (np.sin, "
                "np.array, np.linalg, np.interp, ...)"
            )
    return None


# --------------------------------------------------------------------------- framing


def _pack(payload: bytes) -> bytes:
    return struct.pack(">Q", len(payload)) + payload


def _read_exact(fd: int, n: int) -> bytes | None:
    chunks = []
    while n > 0:
        data = os.read(fd, min(n, 1 << 20))
        if not data:
            return None
        chunks.append(data)
        n -= len(data)
    return b"".join(chunks)


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        n = os.write(fd, view)
        view = view[n:]


# --------------------------------------------------------------------------- child side


class _Violation(BaseException):
    """Raised in the child when the program reaches for something it may not use.

    A ``BaseException`` so that ``except Exception`` in the program does not swallow it; every
    violation is also recorded, so even a bare ``except:`` cannot hide it.
    """

    def __init__(self, kind: str, message: str, line: int | None = None) -> None:
        super().__init__(message)
        self.kind = kind
        self.message = message
        self.line = line


class _CpuTimeLimit(BaseException):
    """Raised in the child by the SIGPROF handler when the CPU budget is spent."""


_violations: list[_Violation] = []


def _violation(kind: str, message: str) -> _Violation:
    line = None
    frame = sys._getframe(1)
    while frame is not None:
        if frame.f_code.co_filename == PROGRAM_FILENAME:
            line = frame.f_lineno
            break
        frame = frame.f_back
    v = _Violation(kind, message, line)
    _violations.append(v)
    return v


_PROXY_INFO: dict[int, tuple[str, types.ModuleType]] = {}
"""Proxy id -> (path relative to numpy, real module); kept out of the proxies' namespaces."""


class _ModuleProxy(types.ModuleType):
    """A copy of a module's allowed attributes; refused names raise a clear violation."""

    def __getattr__(self, name: str) -> Any:
        rel_path, real = _PROXY_INFO.get(id(self), ("", None))
        if self.__name__.startswith("numpy") and not name.startswith("__"):
            rel = f"{rel_path}.{name}" if rel_path else name
            reason = forbidden_numpy_name(rel)
            if reason is None and rel not in ALLOWED_NUMPY_SUBMODULES and real is not None:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    try:
                        value = getattr(real, name, None)
                    except Exception:
                        value = None
                if isinstance(value, types.ModuleType):
                    reason = f"numpy.{rel} is not available in the sandbox"
            if reason is not None:
                raise _violation("forbidden_call", reason)
        raise AttributeError(f"module {self.__name__!r} has no attribute {name!r}")


def _make_proxy(module: types.ModuleType, name: str, rel: str = "") -> _ModuleProxy:
    proxy = _ModuleProxy(name)
    _PROXY_INFO[id(proxy)] = (rel, module)
    is_numpy = name.startswith("numpy")
    for attr in dir(module):
        if attr.startswith("_"):
            continue
        sub = f"{rel}.{attr}" if rel else attr
        if is_numpy and forbidden_numpy_name(sub) is not None:
            continue
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                value = getattr(module, attr)
        except Exception:
            continue
        if is_numpy:
            if isinstance(value, types.ModuleType):
                if sub in ALLOWED_NUMPY_SUBMODULES:
                    proxy.__dict__[attr] = _make_proxy(value, f"numpy.{sub}", sub)
                continue
        elif isinstance(value, types.ModuleType):
            continue
        proxy.__dict__[attr] = value
    return proxy


class _Env:
    """What the worker prepares once (before forking) for every child."""

    def __init__(self) -> None:
        import numpy

        # numpy loads some modules lazily; the child cannot open files, so load them now
        for sub in ("linalg", "fft", "random", "polynomial", "ma", "lib.stride_tricks"):
            __import__(f"numpy.{sub}")
        self.np = numpy
        import ctypes
        import resource  # noqa: F401  (the child cannot import it: no file access)
        import socket  # noqa: F401  (the isolation probe)

        self.libc: Any = ctypes.CDLL(None, use_errno=True)
        self.plan = isolation.IsolationPlan()
        self.allow_unguarded = False
        self.math_proxy = _make_proxy(math, "math")
        self.numpy_proxy = _make_proxy(numpy, "numpy")
        import builtins

        self.builtins: dict[str, Any] = {
            n: getattr(builtins, n) for n in _SAFE_BUILTIN_NAMES if hasattr(builtins, n)
        }
        self.builtins.update(
            __import__=self._import,
            print=_noop_print,
            getattr=_safe_getattr,
            hasattr=_safe_hasattr,
        )

    def _import(
        self,
        name: str,
        globals: Any = None,
        locals: Any = None,
        fromlist: Any = (),
        level: int = 0,
    ) -> Any:
        if not _called_by_import_statement():
            # numpy's C code imports its own helpers through the *caller's* ``__import__``
            # (PyImport_Import), i.e. ours when the caller is the program: let modules that
            # are already loaded through, nothing else.
            if level == 0 and name in sys.modules:
                return _REAL_IMPORT(name, globals, locals, fromlist, level)
            raise _violation("forbidden_import", f"import of {name!r} is not allowed")
        if level != 0:
            raise _violation(
                "forbidden_import",
                "relative imports are not allowed: trajectory programs may import only math "
                "and numpy",
            )
        if name == "math":
            return self.math_proxy
        top, _, rest = str(name).partition(".")
        if top == "numpy":
            if not rest:
                return self.numpy_proxy
            if rest in ALLOWED_NUMPY_SUBMODULES:
                if not fromlist:
                    return self.numpy_proxy
                mod: Any = self.numpy_proxy
                for part in rest.split("."):
                    mod = mod.__dict__[part]
                return mod
            raise _violation(
                "forbidden_import",
                f"import of {name!r} is not allowed: of numpy only its math modules "
                f"({', '.join(sorted(ALLOWED_NUMPY_SUBMODULES))}) may be imported",
            )
        raise _violation(
            "forbidden_import",
            f"import of {name!r} is not allowed: trajectory programs may import only math and "
            "numpy (`import math`, `import numpy as np`)",
        )


_IMPORT_NAME = opcode.opmap["IMPORT_NAME"]
_REAL_IMPORT = __import__


def _called_by_import_statement() -> bool:
    """Whether our ``__import__`` was called by an ``import`` statement of the program.

    Frames: 0 this function, 1 ``_Env._import``, 2 the caller. An ``import`` statement calls
    ``__import__`` from the ``IMPORT_NAME`` instruction of a program frame; a C function
    (numpy) called by the program shows the program frame at a ``CALL`` instead.
    """
    frame = sys._getframe(2)
    if frame.f_code.co_filename != PROGRAM_FILENAME:
        return False
    try:
        return frame.f_code.co_code[frame.f_lasti] == _IMPORT_NAME
    except IndexError:
        return True


def _noop_print(*args: Any, **kwargs: Any) -> None:
    """``print`` inside the sandbox: output is discarded."""


_DYNAMIC_REFUSED = frozenset({"format", "format_map"})
"""Attributes refused through getattr/hasattr only (the static check vets their direct use)."""


def _dynamic_attribute_reason(name: Any, fn: str) -> str | None:
    if type(name) is not str:  # a str subclass could lie to startswith() and ==
        raise _violation(
            "forbidden_call",
            f"{fn}(): the attribute name must be a plain str, got {type(name).__name__}",
        )
    if name in _DYNAMIC_REFUSED:
        return f"access to attribute {name!r} through {fn}() is not allowed"
    return forbidden_attribute(name)


def _safe_getattr(obj: Any, name: str, *default: Any) -> Any:
    reason = _dynamic_attribute_reason(name, "getattr")
    if reason is not None:
        raise _violation("forbidden_call", f"getattr(): {reason}")
    return getattr(obj, name, *default)


def _safe_hasattr(obj: Any, name: str) -> bool:
    reason = _dynamic_attribute_reason(name, "hasattr")
    if reason is not None:
        raise _violation("forbidden_call", f"hasattr(): {reason}")
    return hasattr(obj, name)


def _fmt_limit_bytes(n: float) -> str:
    return f"{n / (1 << 20):.0f} MiB"


def _fmt_phi(phi: float) -> str:
    return f"{phi:.4g}"


class _State:
    """Where the child is: which function and phase are being sampled."""

    function: str | None = None
    phi: float | None = None
    call: str | None = None
    """Set while a function job's function is called: ``"check(ref)"``."""


def _program_line(exc: BaseException, source_lines: list[str]) -> tuple[int | None, str]:
    tb = exc.__traceback__
    line: int | None = None
    while tb is not None:
        if tb.tb_frame.f_code.co_filename == PROGRAM_FILENAME:
            line = tb.tb_lineno
        tb = tb.tb_next
    if line is None:
        # SyntaxError-like exceptions carry their own line number.
        lineno = getattr(exc, "lineno", None)
        if isinstance(lineno, int) and getattr(exc, "filename", None) == PROGRAM_FILENAME:
            line = lineno
    text = ""
    if line is not None and 1 <= line <= len(source_lines):
        text = source_lines[line - 1].strip()
    return line, text


def _where(state: _State, line: int | None, text: str) -> str:
    parts = []
    if state.call is not None:
        parts.append(f"in {state.call}")
    elif state.function is not None and state.phi is not None:
        parts.append(f"in {state.function}(phi={_fmt_phi(state.phi)})")
    elif state.function is None:
        parts.append("in the program's top-level code")
    if line is not None:
        parts.append(f"at line {line}" + (f": `{text}`" if text else ""))
    return " ".join(parts)


def _err(
    kind: str, message: str, line: int | None = None, function: str | None = None
) -> dict[str, Any]:
    return {"kind": kind, "message": message, "line": line, "function": function}


_REQUIRED_TEXT = (
    "A trajectory program must define the functions base_position(phi) -> (x, y, z), "
    "base_orientation(phi) -> (roll, pitch, yaw), and foot_positions(phi) -> 4x3 (feet FL, FR, "
    "RL, RR in the base frame) or joint_positions(phi) -> 12 joint angles, optionally "
    "wheel_velocities(phi) -> 4 on wheeled robots, and the constants DURATION (seconds, "
    "0 < DURATION <= 60), CYCLIC (True/False) and AERIAL (True/False)."
)

_SHAPES: dict[str, tuple[tuple[int, ...], str]] = {
    "base_position": ((3,), "(x, y, z)"),
    "base_orientation": ((3,), "(roll, pitch, yaw)"),
    "foot_positions": ((4, 3), "4 rows (FL, FR, RL, RR) of (x, y, z)"),
    "joint_positions": ((12,), "12 joint angles"),
    "wheel_velocities": ((4,), "4 wheel velocities"),
}


def _exception_error(
    exc: BaseException, state: _State, source_lines: list[str], limits: dict[str, Any]
) -> dict[str, Any]:
    line, text = _program_line(exc, source_lines)
    where = _where(state, line, text)
    fn = state.function
    if isinstance(exc, _Violation):
        return _err(exc.kind, f"{exc.message} ({where})", line, fn)
    if isinstance(exc, _CpuTimeLimit):
        return _err(
            "timeout",
            f"the program exceeded the CPU-time limit of {limits['cpu_s']:g} s ({where}); make "
            "it cheaper: no unbounded loops, closed-form functions of phi",
            line,
            fn,
        )
    if isinstance(exc, MemoryError):
        return _err(
            "memory",
            f"the program exceeded the memory limit of {_fmt_limit_bytes(limits['memory_bytes'])}"
            f" ({where}); do not build huge arrays or lists",
            line,
            fn,
        )
    name = type(exc).__name__
    message = f"{name}: {exc}"
    if isinstance(exc, NameError):
        import builtins

        missing = getattr(exc, "name", None)
        if isinstance(missing, str) and hasattr(builtins, missing):
            message += (
                f" (the builtin {missing!r} is not available in the sandbox; only basic "
                "builtins, math and numpy are)"
            )
    if state.call is not None:
        head = f"{state.call} raised {message}"
        if line is not None:
            head += f" at line {line}" + (f": `{text}`" if text else "")
    elif fn is not None and state.phi is not None:
        head = f"{fn}(phi={_fmt_phi(state.phi)}) raised {message}"
        if line is not None:
            head += f" at line {line}" + (f": `{text}`" if text else "")
    else:
        head = f"the program raised {message} while loading ({where})"
    return _err("exception", head, line, fn)


def _check_constants(g: dict[str, Any], np: Any) -> dict[str, Any] | None:
    d = g["DURATION"]
    if isinstance(d, (bool, np.bool_)) or not isinstance(d, (int, float, np.integer, np.floating)):
        return _err(
            "bad_constant",
            f"DURATION must be a positive number of seconds, got {_short_repr(d)} "
            f"({type(d).__name__})",
            function="DURATION",
        )
    fd = float(d)
    if not math.isfinite(fd) or fd <= 0.0:
        return _err(
            "bad_constant",
            f"DURATION must be a positive, finite number of seconds, got {fd!r}",
            function="DURATION",
        )
    if fd > 60.0:
        return _err(
            "bad_constant",
            f"DURATION must be at most 60 s, got {fd:g}",
            function="DURATION",
        )
    for name in ("CYCLIC", "AERIAL"):
        v = g[name]
        if not isinstance(v, (bool, np.bool_)):
            return _err(
                "bad_constant",
                f"{name} must be True or False, got {_short_repr(v)} ({type(v).__name__})",
                function=name,
            )
    return None


def _short_repr(v: Any) -> str:
    try:
        r = repr(v)
    except Exception:
        r = f"<{type(v).__name__}>"
    return r if len(r) <= 80 else r[:77] + "..."


def _sample(
    g: dict[str, Any],
    name: str,
    phases: list[float],
    state: _State,
    np: Any,
    source_lines: list[str],
    limits: dict[str, Any],
) -> tuple[Any | None, dict[str, Any] | None]:
    fn = g[name]
    shape, desc = _SHAPES[name]
    out = np.empty((len(phases), *shape), dtype=np.float64)
    code = getattr(fn, "__code__", None)
    def_line = getattr(code, "co_firstlineno", None) if code is not None else None
    if getattr(code, "co_filename", None) != PROGRAM_FILENAME:
        def_line = None
    state.function = name
    for i, phi in enumerate(phases):
        state.phi = phi
        try:
            value = fn(phi)
        except BaseException as exc:
            _disarm()
            return None, _exception_error(exc, state, source_lines, limits)
        try:
            arr = np.asarray(value)
            if arr.dtype.kind not in "biuf":
                raise TypeError(f"dtype {arr.dtype}")
        except (_CpuTimeLimit, MemoryError, _Violation) as exc:
            _disarm()
            return None, _exception_error(exc, state, source_lines, limits)
        except BaseException as exc:
            _disarm()
            return None, _err(
                "bad_shape",
                f"{name}(phi) must return {desc} as real numbers (shape {shape}); at "
                f"phi={_fmt_phi(phi)} it returned {_short_repr(value)} of type "
                f"{type(value).__name__}, which is not an array of numbers ({exc})",
                def_line,
                name,
            )
        if arr.shape != shape:
            return None, _err(
                "bad_shape",
                f"{name}(phi) must return {desc}, shape {shape}; at phi={_fmt_phi(phi)} it "
                f"returned shape {tuple(arr.shape)}",
                def_line,
                name,
            )
        out[i] = arr
        if not np.isfinite(out[i]).all():
            return None, _err(
                "non_finite",
                f"{name}(phi) returned a non-finite value (nan or inf) at phi={_fmt_phi(phi)} "
                f"(sample {i}): {_short_repr(arr.tolist())}; check divisions, sqrt/log/acos "
                "domains and tan near pi/2",
                def_line,
                name,
            )
    state.function = None
    state.phi = None
    return out, None


def _disarm() -> None:
    signal.setitimer(signal.ITIMER_PROF, 0.0, 0.0)


def _on_sigprof(signum: int, frame: Any) -> None:
    raise _CpuTimeLimit()


def _address_space_bytes() -> int:
    try:
        with open("/proc/self/statm", "rb") as f:
            pages = int(f.read().split()[0])
        return pages * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return 0


def _nofile_hard() -> int:
    import resource

    hard = resource.getrlimit(resource.RLIMIT_NOFILE)[1]
    return hard if 0 < hard < (1 << 24) else (1 << 20)


def _limit_setter(limits: dict[str, Any]) -> Any:
    """A function setting the child's resource limits (measured now, applied later)."""
    import resource

    base_as = _address_space_bytes()
    cpu = max(1, math.ceil(float(limits.get("total_cpu_s") or limits["cpu_s"]))) + 1
    settings = [
        (resource.RLIMIT_CORE, 0),
        (resource.RLIMIT_CPU, (cpu, cpu + 1)),
        (resource.RLIMIT_AS, base_as + int(limits["memory_bytes"])),
        (resource.RLIMIT_FSIZE, 0),
        (resource.RLIMIT_NOFILE, _CHILD_FD + 1),
        (resource.RLIMIT_NPROC, 0),
    ]

    def apply() -> None:
        for res, value in settings:
            soft, hard = value if isinstance(value, tuple) else (value, value)
            with contextlib.suppress(ValueError, OSError):
                resource.setrlimit(res, (soft, hard))

    return apply


def _neutralize() -> None:
    """Defence in depth: break the obvious file/process/network entry points in the child."""
    import builtins
    import io

    def refused(*args: Any, **kwargs: Any) -> Any:
        raise _violation("forbidden_call", "file, process and network access are not available")

    builtins.open = refused
    io.open = refused
    for name in (
        "system",
        "popen",
        "fork",
        "forkpty",
        "spawnv",
        "spawnve",
        "spawnl",
        "spawnle",
        "execv",
        "execve",
        "execl",
        "execle",
        "execvp",
        "execvpe",
        "kill",
        "killpg",
        "open",
        "remove",
        "unlink",
        "rmdir",
        "mkdir",
        "rename",
        "replace",
        "chmod",
        "chown",
        "posix_spawn",
        "posix_spawnp",
        "putenv",
    ):
        if hasattr(os, name):
            setattr(os, name, refused)
    for modname, attrs in (
        ("socket", ("socket", "create_connection", "socketpair")),
        ("subprocess", ("Popen", "run", "call", "check_call", "check_output")),
        ("ctypes", ("CDLL", "PyDLL", "cdll", "pydll")),
    ):
        mod = sys.modules.get(modname)
        if mod is not None:
            for attr in attrs:
                if hasattr(mod, attr):
                    setattr(mod, attr, refused)


def _exec_program(
    source: str,
    env: _Env,
    state: _State,
    source_lines: list[str],
    limits: dict[str, Any],
    timings: dict[str, float],
) -> tuple[dict[str, Any] | None, dict[str, Any] | None]:
    """Arm the CPU timer and execute the program's top level with the restricted builtins.

    Returns the program's globals, or the error (the timer is then disarmed).
    """
    signal.signal(signal.SIGPROF, _on_sigprof)
    signal.setitimer(signal.ITIMER_PROF, float(limits["cpu_s"]), 0.05)
    t0 = time.perf_counter()
    g: dict[str, Any] = {"__builtins__": env.builtins, "__name__": "trajectory_program"}
    try:
        code = compile(source, PROGRAM_FILENAME, "exec", dont_inherit=True)
        exec(code, g)
    except SyntaxError as exc:
        _disarm()
        return None, _err("syntax", f"SyntaxError: {exc.msg}", exc.lineno)
    except BaseException as exc:
        _disarm()
        return None, _exception_error(exc, state, source_lines, limits)
    timings["exec"] = (time.perf_counter() - t0) * 1e3
    return g, None


def _violation_error() -> dict[str, Any] | None:
    """The first violation the program hid (e.g. with a bare ``except:``), if any."""
    if not _violations:
        return None
    v = _violations[0]
    where = f" (line {v.line})" if v.line is not None else ""
    return _err(v.kind, v.message + where, v.line)


def _child_run(job: dict[str, Any], env: _Env) -> tuple[dict[str, Any], list[Any]]:
    """Execute and sample the program; returns (header, arrays). Runs inside the child."""
    np = env.np
    limits = job["limits"]
    source: str = job["source"]
    source_lines = source.splitlines()
    phases = [float(p) for p in job["phases"]]
    state = _State()
    timings: dict[str, float] = {}

    g, error = _exec_program(source, env, state, source_lines, limits, timings)
    if error is not None:
        return {"ok": False, "error": error}, []
    assert g is not None

    try:
        missing = [n for n in ("base_position", "base_orientation") if n not in g]
        if "foot_positions" not in g and "joint_positions" not in g:
            missing.append("foot_positions (or joint_positions)")
        missing += [c for c in ("DURATION", "CYCLIC", "AERIAL") if c not in g]
        if missing:
            _disarm()
            return {
                "ok": False,
                "error": _err(
                    "missing_function",
                    f"the program does not define {', '.join(missing)}. {_REQUIRED_TEXT}",
                    function=missing[0].split(" ")[0],
                ),
            }, []
        names = ["base_position", "base_orientation"]
        names += [n for n in ("foot_positions", "joint_positions") if n in g]
        if job.get("wheels") and "wheel_velocities" in g:
            names.append("wheel_velocities")
        for n in names:
            if not callable(g[n]):
                _disarm()
                return {
                    "ok": False,
                    "error": _err(
                        "missing_function",
                        f"{n} is defined but is not a function (got {type(g[n]).__name__}); "
                        f"define it as `def {n}(phi): ...`. {_REQUIRED_TEXT}",
                        function=n,
                    ),
                }, []
        bad = _check_constants(g, np)
        if bad is not None:
            _disarm()
            return {"ok": False, "error": bad}, []
        constants = {
            "DURATION": float(g["DURATION"]),
            "CYCLIC": bool(g["CYCLIC"]),
            "AERIAL": bool(g["AERIAL"]),
        }
        t1 = time.perf_counter()
        arrays: list[tuple[str, Any]] = []
        for n in names:
            out, error = _sample(g, n, phases, state, np, source_lines, limits)
            if error is not None:
                _disarm()
                return {"ok": False, "error": error}, []
            arrays.append((n, out))
        _disarm()
        timings["sampling"] = (time.perf_counter() - t1) * 1e3
    except BaseException as exc:
        _disarm()
        return {"ok": False, "error": _exception_error(exc, state, source_lines, limits)}, []

    hidden = _violation_error()
    if hidden is not None:
        return {"ok": False, "error": hidden}, []
    header: dict[str, Any] = {"ok": True, "constants": constants, "timings": timings, "arrays": []}
    blobs = []
    offset = 0
    for n, arr in arrays:
        data = np.ascontiguousarray(arr, dtype="<f8").tobytes()
        header["arrays"].append(
            {"name": n, "shape": list(arr.shape), "offset": offset, "nbytes": len(data)}
        )
        blobs.append(data)
        offset += len(data)
    return header, blobs


class _BadValue(Exception):
    """A function job's return value is not JSON-compatible (``kind``: the error kind)."""

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        self.kind = kind


_MAX_DEPTH = 32


def _jsonable(value: Any, np: Any, depth: int = 0) -> Any:
    """``value`` as plain JSON data (numpy scalars and numeric arrays converted), or raise."""
    if depth > _MAX_DEPTH:
        raise _BadValue("bad_shape", f"it is nested more than {_MAX_DEPTH} levels deep")
    t = type(value)
    if value is None or t is bool or t is str or t is int:
        return value
    if t is float or isinstance(value, np.floating):
        f = float(value)
        if not math.isfinite(f):
            raise _BadValue("non_finite", f"it contains a non-finite number ({f!r})")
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
                raise _BadValue("bad_shape", f"it has a dict key of type {type(k).__name__}")
            out[k] = _jsonable(v, np, depth + 1)
        return out
    raise _BadValue(
        "bad_shape",
        f"it contains {_short_repr(value)} of type {t.__name__}; return numbers, booleans, "
        "strings, lists/tuples or dicts of them (numpy scalars and numeric arrays are "
        "converted)",
    )


def _decode_arrays(job: dict[str, Any], data: bytes, np: Any) -> dict[str, Any]:
    """The function job's read-only arrays and scalars, by name."""
    out: dict[str, Any] = {}
    for spec in job.get("arrays") or ():
        dtype = _ARRAY_DTYPES[spec["dtype"]]
        shape = tuple(int(d) for d in spec["shape"])
        offset, nbytes = int(spec["offset"]), int(spec["nbytes"])
        count = math.prod(shape)
        if nbytes != count * np.dtype(dtype).itemsize or offset < 0 or offset + nbytes > len(data):
            raise ValueError(f"malformed array {spec['name']!r}")
        arr = np.frombuffer(data, dtype=dtype, count=count, offset=offset).reshape(shape)
        arr.setflags(write=False)
        out[str(spec["name"])] = arr
    for name, value in (job.get("scalars") or {}).items():
        out[str(name)] = value if isinstance(value, bool) else float(value)
    return out


def _child_run_function(job: dict[str, Any], env: _Env, data: bytes) -> dict[str, Any]:
    """Execute the program and call ``job["function"](ref)``; returns the reply header."""
    np = env.np
    limits = job["limits"]
    source: str = job["source"]
    name = str(job["function"])
    source_lines = source.splitlines()
    state = _State()
    timings: dict[str, float] = {}
    ref = types.MappingProxyType(_decode_arrays(job, data, np))

    g, error = _exec_program(source, env, state, source_lines, limits, timings)
    if error is not None:
        return {"ok": False, "error": error}
    assert g is not None
    try:
        fn = g.get(name)
        if fn is None or not callable(fn):
            _disarm()
            what = "does not define" if fn is None else "defines, but not as a function,"
            return {
                "ok": False,
                "error": _err(
                    "missing_function",
                    f"the program {what} {name}; define it as `def {name}(ref): ...`",
                    function=name,
                ),
            }
        code = getattr(fn, "__code__", None)
        def_line = getattr(code, "co_firstlineno", None)
        if getattr(code, "co_filename", None) != PROGRAM_FILENAME:
            def_line = None
        state.function = name
        state.call = f"{name}(ref)"
        t1 = time.perf_counter()
        try:
            value = fn(ref)
        except BaseException as exc:
            _disarm()
            return {"ok": False, "error": _exception_error(exc, state, source_lines, limits)}
        try:
            value = _jsonable(value, np)
            text = json.dumps(value, allow_nan=False)
        except _BadValue as exc:
            _disarm()
            return {
                "ok": False,
                "error": _err(
                    exc.kind, f"{name}(ref) returned an unusable value: {exc}", def_line, name
                ),
            }
        except (_CpuTimeLimit, MemoryError, _Violation) as exc:
            _disarm()
            return {"ok": False, "error": _exception_error(exc, state, source_lines, limits)}
        _disarm()
        timings["call"] = (time.perf_counter() - t1) * 1e3
    except BaseException as exc:
        _disarm()
        return {"ok": False, "error": _exception_error(exc, state, source_lines, limits)}
    if len(text) > MAX_FUNCTION_REPLY:
        return {
            "ok": False,
            "error": _err(
                "bad_shape",
                f"{name}(ref) returned a value of {len(text)} bytes of JSON, more than the "
                f"limit of {MAX_FUNCTION_REPLY}",
                def_line,
                name,
            ),
        }
    hidden = _violation_error()
    if hidden is not None:
        return {"ok": False, "error": hidden}
    return {"ok": True, "value": value, "timings": timings}


def _child_run_unguarded(job: dict[str, Any], env: _Env) -> dict[str, Any]:
    """Test-only: run ``job["source"]`` with the real builtins, no static check and no
    Python-level guard, inside the isolated child; reply ``RESULT`` (JSON data) or the error.
    """
    import builtins

    if not env.allow_unguarded:
        return {"ok": False, "error": _err("sandbox", "unguarded jobs are not enabled")}
    g: dict[str, Any] = {"__builtins__": builtins, "__name__": "__unguarded__"}
    try:
        exec(compile(job["source"], PROGRAM_FILENAME, "exec"), g)
        value = _jsonable(g.get("RESULT"), env.np)
    except BaseException as exc:
        return {"ok": False, "error": _err("exception", f"{type(exc).__name__}: {exc}")}
    return {"ok": True, "value": value}


def _probe_isolation(env: _Env) -> None:
    """Fork one throw-away child that applies the plan and tries ``open`` and ``socket``;
    the plan loses its seccomp layer unless both fail with EPERM there."""
    plan = env.plan
    if not plan.seccomp:
        return
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:
        try:
            os.close(r)
            os.dup2(w, _CHILD_FD)
            isolation.enter_child(plan, env.libc, lambda: None, os.getppid())
            reply = json.dumps(isolation.probe_refusals()).encode()
        except BaseException as exc:
            reply = json.dumps({"error": f"{type(exc).__name__}: {exc}"}).encode()
        with contextlib.suppress(BaseException):
            os.write(_CHILD_FD, reply[:4096])
        os._exit(0)
    os.close(w)
    data = b""
    with contextlib.suppress(OSError):
        ready, _, _ = select.select([r], [], [], 10.0)
        data = os.read(r, 4096) if ready else b""
    os.close(r)
    with contextlib.suppress(OSError):
        os.kill(pid, signal.SIGKILL)
    os.waitpid(pid, 0)
    try:
        result = json.loads(data)
    except ValueError:
        result = {"error": "the probe child sent nothing"}
    if result != {"open": "EPERM", "socket": "EPERM"}:
        plan.seccomp = False
        plan.problems.append(f"seccomp filter did not take ({result})")


def _child_main(
    job: dict[str, Any],
    env: _Env,
    wfd: int,
    worker_pid: int,
    data: bytes = b"",
    in_fd: int | None = None,
) -> None:
    """Body of the forked child; never returns."""
    write = os.write
    exit_ = os._exit
    try:
        devnull = os.open(os.devnull, os.O_RDWR)
        for fd in (0, 1, 2):
            os.dup2(devnull, fd)
        if in_fd is not None:
            os.dup2(in_fd, isolation.READ_FD)
        if wfd != _CHILD_FD:
            os.dup2(wfd, _CHILD_FD)
        keep = env.plan.root_fd
        top = max(1 << 16, _nofile_hard())
        if keep is None or keep <= _CHILD_FD:
            os.closerange(_CHILD_FD + 1, top)
        else:
            os.closerange(_CHILD_FD + 1, keep)
            os.closerange(keep + 1, top)
        apply_limits = _limit_setter(job["limits"])
        try:
            isolation.enter_child(env.plan, env.libc, apply_limits, worker_pid)
        except BaseException:
            exit_(isolation.EXIT_ISOLATION_FAILED)
        warnings.simplefilter("ignore")  # numpy's RuntimeWarnings: results are checked anyway
        fault = job.get("fault")  # test hooks: simulate a crash of the child
        if fault == "segv":
            os.kill(os.getpid(), signal.SIGSEGV)
        elif fault == "exit":
            exit_(3)
        kind = job.get("kind")
        if kind != "unguarded":  # test-only kind: full Python, the OS layer alone
            _neutralize()
        try:
            if kind == "serve":
                _child_serve(job, env)
            if kind == "unguarded":
                header, blobs = _child_run_unguarded(job, env), []
            elif kind == "function":
                header, blobs = _child_run_function(job, env, data), []
            else:
                header, blobs = _child_run(job, env)
        except BaseException as exc:  # anything left is a sandbox failure
            _disarm()
            if isinstance(exc, MemoryError):
                error = _err(
                    "memory",
                    "the program exceeded the memory limit of "
                    f"{_fmt_limit_bytes(job['limits']['memory_bytes'])}",
                )
            elif isinstance(exc, _CpuTimeLimit):
                error = _err(
                    "timeout",
                    f"the program exceeded the CPU-time limit of {job['limits']['cpu_s']:g} s",
                )
            else:
                error = _err("sandbox", f"the sandbox child failed: {type(exc).__name__}: {exc}")
            header, blobs = {"ok": False, "error": error}, []
        head = json.dumps(header).encode()
        body = b"".join([struct.pack(">Q", len(head)), head, *blobs])
        payload = struct.pack(">Q", len(body)) + body
        view = memoryview(payload)
        while view:
            n = write(_CHILD_FD, view)
            view = view[n:]
        exit_(0)
    except BaseException:
        exit_(70)


# --------------------------------------------------------------------------- worker side


def _kill_group(pid: int) -> None:
    """SIGKILL the job's process group (its leader ``pid`` is not reaped yet, so the id is
    still ours)."""
    with contextlib.suppress(OSError):
        os.killpg(pid, signal.SIGKILL)


def _reap(pid: int, deadline: float) -> tuple[int, Any]:
    """Wait for child ``pid``, killing it once ``deadline`` (perf_counter) has passed; then
    kill what is left of its process group."""
    status, usage = _wait(pid, deadline)
    _kill_group(pid)
    return status, usage


def _wait(pid: int, deadline: float) -> tuple[int, Any]:
    killed = False
    while True:
        wpid, status, usage = os.wait4(pid, 0 if killed else os.WNOHANG)
        if wpid == pid:
            return status, usage
        if time.perf_counter() > deadline:
            _kill_group(pid)
            killed = True
        else:
            time.sleep(0.0002)


def _run_job(job: dict[str, Any], env: _Env, data: bytes = b"") -> tuple[bytes, int | None]:
    """Run one job in a forked child.

    Returns the reply for the parent and, when the child sent a complete reply and may still be
    exiting, its pid (the caller reaps it with :func:`_reap` after answering the parent).
    """
    wall_s = float(job["limits"]["wall_s"])
    if job.get("kind") == "function":
        max_reply = 2 * MAX_FUNCTION_REPLY + (1 << 16)
    else:
        max_reply = (1 << 20) + 8 * 40 * max(1, len(job.get("phases", ())))
    meta: dict[str, Any] = {
        "exit": None,
        "signal": None,
        "wall_timeout": False,
        "too_big": False,
        "cpu_s": 0.0,
    }
    r, w = os.pipe()
    worker_pid = os.getpid()
    t0 = time.perf_counter()
    try:
        pid = os.fork()
    except OSError as exc:
        os.close(r)
        os.close(w)
        meta["fork_error"] = f"{type(exc).__name__}: {exc}"
        return _pack(_pack(json.dumps(meta).encode())), None
    if pid == 0:  # child
        try:
            os.close(r)
            _child_main(job, env, w, worker_pid, data)
        finally:
            os._exit(70)
    os.close(w)
    with contextlib.suppress(OSError):
        os.setpgid(pid, pid)  # also done by the child: no race with the kill at job end
    meta["fork_ms"] = (time.perf_counter() - t0) * 1e3
    deadline = t0 + wall_s
    buf = bytearray()
    expected: int | None = None
    try:
        while True:
            remaining = deadline - time.perf_counter()
            if remaining <= 0:
                meta["wall_timeout"] = True
                break
            ready, _, _ = select.select([r], [], [], remaining)
            if not ready:
                continue
            data = os.read(r, 1 << 20)
            if not data:
                break
            buf += data
            if expected is None and len(buf) >= 8:
                (expected,) = struct.unpack(">Q", buf[:8])
                if expected > max_reply:
                    meta["too_big"] = True
                    break
            if expected is not None and len(buf) >= 8 + expected:
                break  # complete: answer now, reap afterwards
    finally:
        os.close(r)
    if expected is not None and len(buf) == 8 + expected:
        meta["child_ms"] = (time.perf_counter() - t0) * 1e3
        return _pack(_pack(json.dumps(meta).encode()) + bytes(buf[8:])), pid
    if meta["wall_timeout"] or meta["too_big"]:
        _kill_group(pid)
    status, usage = _reap(pid, deadline)
    meta["child_ms"] = (time.perf_counter() - t0) * 1e3
    meta["cpu_s"] = usage.ru_utime + usage.ru_stime
    meta["maxrss_kb"] = usage.ru_maxrss
    if os.WIFSIGNALED(status):
        meta["signal"] = os.WTERMSIG(status)
    elif os.WIFEXITED(status):
        meta["exit"] = os.WEXITSTATUS(status)
    return _pack(_pack(json.dumps(meta).encode())), None


def _serve(job: dict[str, Any], env: _Env, in_fd: int, out_fd: int) -> None:
    """Hand the caller's pipes to one long-lived isolated child that loads the program and
    answers calls of one function
    (:class:`reference_gen.sandbox.isolated_function.IsolatedFunction`);
    wait until it exits (the caller closed its pipe, or killed this worker: pdeathsig)."""
    pid = os.fork()
    if pid == 0:
        try:
            _child_main(job, env, out_fd, os.getppid(), in_fd=in_fd)
        finally:
            os._exit(70)
    with contextlib.suppress(OSError):
        os.setpgid(pid, pid)
    os.close(in_fd)
    os.close(out_fd)
    with contextlib.suppress(ChildProcessError):
        os.waitpid(pid, 0)
    _kill_group(pid)


_MAX_CALL_BYTES = 1 << 28
"""Largest request a serving child accepts, bytes."""


def _child_serve(job: dict[str, Any], env: _Env) -> None:
    """Body of a serving child: load the program, say whether it loaded, then answer calls
    ``[8-byte length][8-byte header length][header JSON][array bytes]`` on fd 0 with replies
    of the same shape on fd 3 until fd 0 closes; never returns."""
    np = env.np
    limits = job["limits"]
    source: str = job["source"]
    name = str(job["function"])
    source_lines = source.splitlines()
    state = _State()
    timings: dict[str, float] = {}

    def reply(header: dict[str, Any], blobs: list[bytes] = ()) -> None:  # type: ignore[assignment]
        head = json.dumps(header).encode()
        body = b"".join([struct.pack(">Q", len(head)), head, *blobs])
        _write_all(_CHILD_FD, struct.pack(">Q", len(body)) + body)

    g, error = _exec_program(source, env, state, source_lines, limits, timings)
    fn = None if g is None else g.get(name)
    if error is None and not callable(fn):
        error = _err(
            "missing_function", f"the program does not define {name}(ref) as a function", None, name
        )
    if error is None:
        error = _violation_error()
    reply({"ok": error is None, "error": error, "timings": timings})
    if error is not None:
        os._exit(0)
    state.function = name
    state.call = f"{name}(ref)"
    while True:
        head = _read_exact(isolation.READ_FD, 8)
        if head is None:
            os._exit(0)
        (n,) = struct.unpack(">Q", head)
        if n > _MAX_CALL_BYTES:
            os._exit(0)
        payload = _read_exact(isolation.READ_FD, n)
        if payload is None:
            os._exit(0)
        (hlen,) = struct.unpack(">Q", payload[:8])
        call = json.loads(payload[8 : 8 + hlen])
        ref = types.MappingProxyType(_decode_arrays(call, payload[8 + hlen :], np))
        _violations.clear()
        t0 = time.perf_counter()
        signal.setitimer(signal.ITIMER_PROF, float(limits["cpu_s"]), 0.05)
        try:
            value = fn(ref)  # type: ignore[misc]
            outputs = value if isinstance(value, dict) else {"": value}
            arrays = {}
            for key, v in outputs.items():
                if type(key) is not str or len(key) > 64:
                    raise _BadValue("bad_shape", "dict keys must be short strings")
                a = np.asarray(v)
                if a.dtype.kind not in "biuf":
                    raise _BadValue("bad_shape", f"{key or 'the value'} is not an array of numbers")
                arrays[key] = np.ascontiguousarray(a, dtype="<f8")
            _disarm()
            hidden = _violation_error()
        except _BadValue as exc:
            _disarm()
            reply({"ok": False, "error": _err(exc.kind, f"{name}(ref) returned {exc}", None, name)})
            continue
        except BaseException as exc:
            _disarm()
            reply({"ok": False, "error": _exception_error(exc, state, source_lines, limits)})
            continue
        if hidden is not None:
            reply({"ok": False, "error": hidden})
            continue
        specs, blobs, offset = [], [], 0
        for key, a in arrays.items():
            data = a.tobytes()
            specs.append(
                {"name": key, "shape": list(a.shape), "offset": offset, "nbytes": len(data)}
            )
            blobs.append(data)
            offset += len(data)
        ms = (time.perf_counter() - t0) * 1e3
        reply({"ok": True, "arrays": specs, "dict": isinstance(value, dict), "call_ms": ms}, blobs)


def main() -> None:
    """Serve jobs from stdin until it closes."""
    import gc

    in_fd = os.dup(0)
    out_fd = os.dup(1)
    devnull = os.open(os.devnull, os.O_RDWR)
    os.dup2(devnull, 0)
    os.dup2(devnull, 1)
    os.close(devnull)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    env = _Env()
    env.allow_unguarded = "--allow-unguarded" in sys.argv
    if "--no-os-layer" in sys.argv:  # benchmark baseline only: no namespaces, uid or seccomp
        env.plan = isolation.IsolationPlan(problems=["OS layer off (benchmark baseline)"])
    else:
        env.plan = isolation.prepare_worker(seccomp="--no-seccomp" not in sys.argv)
        _probe_isolation(env)
    gc.collect()
    gc.freeze()
    greeting = {"ready": True, "isolation": env.plan.to_json()}
    _write_all(out_fd, _pack(json.dumps(greeting).encode()))
    while True:
        head = _read_exact(in_fd, 8)
        if head is None:
            return
        (n,) = struct.unpack(">Q", head)
        payload = _read_exact(in_fd, n)
        if payload is None:
            return
        pending: int | None = None
        try:
            (hlen,) = struct.unpack(">Q", payload[:8])
            job = json.loads(payload[8 : 8 + hlen])
            if job.get("kind") == "serve":
                _serve(job, env, in_fd, out_fd)
                return
            reply, pending = _run_job(job, env, payload[8 + hlen :])
        except Exception as exc:
            meta = {"worker_error": f"{type(exc).__name__}: {exc}"}
            reply = _pack(_pack(json.dumps(meta).encode()))
        _write_all(out_fd, reply)
        if pending is not None:
            _reap(pending, time.perf_counter() + 1.0)


if __name__ == "__main__":
    main()
