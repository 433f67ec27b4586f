"""The restricted environment a program runs in, inside the sandbox's child (worker side).

Restricted builtins (:data:`~reference_gen.sandbox.policy.SAFE_BUILTIN_NAMES`, a no-op
``print``, a ``getattr`` / ``hasattr`` that refuse private and frame attributes), an
``__import__`` that hands out proxies of ``math`` and numpy without file IO, the CPU timer that
interrupts the program, and :func:`neutralize`, which breaks the obvious file, process and
network entry points once the child is isolated. What the program reaches for and may not use
raises a :class:`Violation` and is recorded in :data:`violations`, so a bare ``except:`` in
the program cannot hide it.

Imports the standard library, numpy and its siblings only: the worker loads it by its path.
"""

from __future__ import annotations

import builtins
import ctypes
import io
import math
import opcode
import os
import resource  # noqa: F401  (imported before any fork: the child cannot open files)
import signal
import socket  # noqa: F401  (likewise, for the isolation probe)
import sys
import types
import warnings
from typing import Any

import numpy

from . import isolation, policy


class Violation(BaseException):
    """Raised in the child when the program reaches for something it may not use.

    A ``BaseException`` so that ``except Exception`` in the program does not swallow it; every
    violation is also recorded, so even a bare ``except:`` cannot hide it.
    """

    def __init__(self, kind: str, message: str, line: int | None = None) -> None:
        super().__init__(message)
        self.kind = kind
        self.message = message
        self.line = line


class CpuTimeLimit(BaseException):
    """Raised in the child by the SIGPROF handler when the CPU budget is spent."""


violations: list[Violation] = []


def violation(kind: str, message: str) -> Violation:
    line = None
    frame = sys._getframe(1)
    while frame is not None:
        if frame.f_code.co_filename == policy.PROGRAM_FILENAME:
            line = frame.f_lineno
            break
        frame = frame.f_back
    v = Violation(kind, message, line)
    violations.append(v)
    return v


_PROXY_INFO: dict[int, tuple[str, types.ModuleType]] = {}
"""Proxy id -> (path relative to numpy, real module); kept out of the proxies' namespaces."""


class ModuleProxy(types.ModuleType):
    """A copy of a module's allowed attributes; refused names raise a clear violation."""

    def __getattr__(self, name: str) -> Any:
        rel_path, real = _PROXY_INFO.get(id(self), ("", None))
        if self.__name__.startswith("numpy") and not name.startswith("__"):
            rel = f"{rel_path}.{name}" if rel_path else name
            reason = policy.forbidden_numpy_name(rel)
            if reason is None and rel not in policy.ALLOWED_NUMPY_SUBMODULES and real is not None:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    try:
                        value = getattr(real, name, None)
                    except Exception:
                        value = None
                if isinstance(value, types.ModuleType):
                    reason = f"numpy.{rel} is not available in the sandbox"
            if reason is not None:
                raise violation("forbidden_call", reason)
        raise AttributeError(f"module {self.__name__!r} has no attribute {name!r}")


def make_proxy(module: types.ModuleType, name: str, rel: str = "") -> ModuleProxy:
    proxy = ModuleProxy(name)
    _PROXY_INFO[id(proxy)] = (rel, module)
    is_numpy = name.startswith("numpy")
    for attr in dir(module):
        if attr.startswith("_"):
            continue
        sub = f"{rel}.{attr}" if rel else attr
        if is_numpy and policy.forbidden_numpy_name(sub) is not None:
            continue
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                value = getattr(module, attr)
        except Exception:
            continue
        if is_numpy:
            if isinstance(value, types.ModuleType):
                if sub in policy.ALLOWED_NUMPY_SUBMODULES:
                    proxy.__dict__[attr] = make_proxy(value, f"numpy.{sub}", sub)
                continue
        elif isinstance(value, types.ModuleType):
            continue
        proxy.__dict__[attr] = value
    return proxy


class Environment:
    """What the worker prepares once (before forking) for every child."""

    def __init__(self) -> None:
        # numpy loads some modules lazily; the child cannot open files, so load them now
        for sub in ("linalg", "fft", "random", "polynomial", "ma", "lib.stride_tricks"):
            __import__(f"numpy.{sub}")
        self.np = numpy
        self.libc: Any = ctypes.CDLL(None, use_errno=True)
        self.plan = isolation.IsolationPlan()
        self.allow_unguarded = False
        self.math_proxy = make_proxy(math, "math")
        self.numpy_proxy = make_proxy(numpy, "numpy")
        self.builtins: dict[str, Any] = {
            n: getattr(builtins, n) for n in policy.SAFE_BUILTIN_NAMES if hasattr(builtins, n)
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
            raise violation("forbidden_import", f"import of {name!r} is not allowed")
        if level != 0:
            raise violation(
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
            if rest in policy.ALLOWED_NUMPY_SUBMODULES:
                if not fromlist:
                    return self.numpy_proxy
                mod: Any = self.numpy_proxy
                for part in rest.split("."):
                    mod = mod.__dict__[part]
                return mod
            raise violation(
                "forbidden_import",
                f"import of {name!r} is not allowed: of numpy only its math modules "
                f"({', '.join(sorted(policy.ALLOWED_NUMPY_SUBMODULES))}) may be imported",
            )
        raise violation(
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
    if frame.f_code.co_filename != policy.PROGRAM_FILENAME:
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
        raise violation(
            "forbidden_call",
            f"{fn}(): the attribute name must be a plain str, got {type(name).__name__}",
        )
    if name in _DYNAMIC_REFUSED:
        return f"access to attribute {name!r} through {fn}() is not allowed"
    return policy.forbidden_attribute(name)


def _safe_getattr(obj: Any, name: str, *default: Any) -> Any:
    reason = _dynamic_attribute_reason(name, "getattr")
    if reason is not None:
        raise violation("forbidden_call", f"getattr(): {reason}")
    return getattr(obj, name, *default)


def _safe_hasattr(obj: Any, name: str) -> bool:
    reason = _dynamic_attribute_reason(name, "hasattr")
    if reason is not None:
        raise violation("forbidden_call", f"hasattr(): {reason}")
    return hasattr(obj, name)


def arm(cpu_s: float) -> None:
    """Start the CPU timer: the program is interrupted with :class:`CpuTimeLimit` after
    ``cpu_s`` seconds of CPU (checked every 50 ms)."""
    signal.signal(signal.SIGPROF, _on_sigprof)
    signal.setitimer(signal.ITIMER_PROF, float(cpu_s), 0.05)


def disarm() -> None:
    """Stop the CPU timer."""
    signal.setitimer(signal.ITIMER_PROF, 0.0, 0.0)


def _on_sigprof(signum: int, frame: Any) -> None:
    raise CpuTimeLimit()


def neutralize() -> None:
    """Defence in depth: break the obvious file/process/network entry points in the child."""

    def refused(*args: Any, **kwargs: Any) -> Any:
        raise violation("forbidden_call", "file, process and network access are not available")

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
