"""The restricted environment a program runs in, inside the sandbox's child (worker side).

Restricted builtins (:data:`~reference_gen.sandbox.policy.SAFE_BUILTIN_NAMES`, a no-op
``print``, a ``getattr`` / ``hasattr`` that refuse private and frame attributes), an
``__import__`` that hands out proxies of ``math`` and numpy without file IO, the CPU timer that
interrupts the program, and :func:`neutralize`, which breaks the obvious file, process and
network entry points once the child is isolated. What the program reaches for and may not use
raises a :class:`Violation` and is recorded in :data:`violations`, so a bare ``except:`` in
the program cannot hide it.

A serving child runs many namespaces of one program against the same environment, so nothing
in it the program can reach holds state from one namespace to the next: the restricted
builtins are callables without attributes, numpy's mutable module-level tables and the
polynomial classes' default arrays are read-only copies, numpy's entry points to uninitialised
memory hand out zeros (not what an earlier call left there: :mod:`.numpy_guards`, which also
keeps the raw memory of Python objects out of the program's reach), and :func:`new_namespace`
reseeds numpy's global generator, empties numpy's caches and starts a fresh context (numpy's
error and print settings) before each namespace's top level runs. A class derived from a numpy
array or scalar type is refused (it could misreport its dtype to numpy's own code and to the
guards). A function program (a function job, or one a serving child serves) is also
:data:`sealed`: the module proxies refuse attribute changes, and :func:`compile_program`
routes every attribute assignment or deletion of the program through :data:`ATTRIBUTE_GUARD`,
which lets it change only objects the program made itself (instances of its classes, its
classes and functions, new arrays), never numpy's functions, ufuncs or cached objects. A
trajectory program runs once in a child of its own and is not sealed.

Imports the standard library, numpy and its siblings only: the worker loads it by its path.
"""

from __future__ import annotations

import ast
import builtins
import contextvars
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

from . import isolation, numpy_guards, policy, violation_log

Violation = violation_log.Violation  # (read here by jobs and serving)
violation = violation_log.violation
violations = violation_log.violations


class CpuTimeLimit(BaseException):
    """Raised in the child by the SIGPROF handler when the CPU budget is spent."""


_PROXY_INFO: dict[int, tuple[str, types.ModuleType]] = {}
"""Proxy id -> (path relative to numpy, real module); kept out of the proxies' namespaces."""

sealed = False
"""Whether this child's program may change only what it made itself (a function program:
:mod:`.jobs` sets it before loading); see the module docstring."""


def _shared_change_message(what: str, name: str) -> str:
    return (
        f"changing attribute {name!r} of {what} is not allowed: it is shared by every call, "
        "and a program keeps no state between calls; keep values in your own variables, "
        "classes or their instances"
    )


class ModuleProxy(types.ModuleType):
    """A copy of a module's allowed attributes; refused names raise a clear violation, and a
    :data:`sealed` program cannot set or delete its attributes (it is shared by every
    namespace)."""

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

    def __setattr__(self, name: str, value: Any) -> None:
        if sealed:
            raise violation("forbidden_call", _shared_change_message(_describe(self), name))
        super().__setattr__(name, value)

    def __delattr__(self, name: str) -> None:
        if sealed:
            raise violation("forbidden_call", _shared_change_message(_describe(self), name))
        super().__delattr__(name)


def make_proxy(module: types.ModuleType, name: str, rel: str = "") -> ModuleProxy:
    """A proxy of ``module``'s allowed attributes (numpy submodules proxied in turn), with its
    mutable values frozen and numpy's raw- and uninitialised-memory entry points guarded
    (:func:`.numpy_guards.replacement`)."""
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
            proxy.__dict__[attr] = numpy_guards.replacement(sub, value)
        elif not isinstance(value, types.ModuleType):
            proxy.__dict__[attr] = numpy_guards.frozen(value)
    return proxy


class _Builtin:
    """A restricted builtin: a callable with no attributes, so that no namespace can leave
    anything on it for the next one."""

    __slots__ = ()
    label = "builtin"
    """The builtin's name, for messages."""


class _Print(_Builtin):
    """``print`` inside the sandbox: output is discarded."""

    __slots__ = ()
    label = "print"

    def __call__(self, *args: Any, **kwargs: Any) -> None:
        return None


class _GetAttr(_Builtin):
    """``getattr`` that refuses private and frame attributes."""

    __slots__ = ()
    label = "getattr"

    def __call__(self, obj: Any, name: str, *default: Any) -> Any:
        reason = _dynamic_attribute_reason(name, "getattr", obj)
        if reason is not None:
            raise violation("forbidden_call", f"getattr(): {reason}")
        return getattr(obj, name, *default)


class _HasAttr(_Builtin):
    """``hasattr`` that refuses private and frame attributes."""

    __slots__ = ()
    label = "hasattr"

    def __call__(self, obj: Any, name: str) -> bool:
        reason = _dynamic_attribute_reason(name, "hasattr", obj)
        if reason is not None:
            raise violation("forbidden_call", f"hasattr(): {reason}")
        return hasattr(obj, name)


program_classes: set[type] = set()
"""The classes the current namespace's program has created (:class:`_BuildClass`); cleared by
:func:`new_namespace`."""

_REAL_BUILD_CLASS = builtins.__build_class__


class _BuildClass(_Builtin):
    """``__build_class__`` (what a ``class`` statement calls), recording the class as the
    program's own: :data:`ATTRIBUTE_GUARD` lets the program change it and its instances.

    A ``class`` statement with keywords (``metaclass=...``) is refused, and so is one whose
    metaclass (a base's type) returns anything but the class its body made: recorded, a
    shared object such as ``np.poly1d`` would take the program's attributes (state from one
    call to the next) and have its own deleted when the namespace is emptied. So is a class
    derived from a numpy array or scalar type (:func:`.numpy_guards.numpy_base`): it could
    answer ``dtype`` or ``shape`` for numpy's own code and the guards."""

    __slots__ = ()
    label = "__build_class__"

    def __call__(self, body: Any, name: Any, *bases: Any, **kwargs: Any) -> Any:
        if kwargs:
            raise violation("forbidden_call", policy.CLASS_KEYWORDS_MESSAGE)
        for base in bases:
            if isinstance(base, type):
                _refuse_numpy_base(name, base)
        cls = _REAL_BUILD_CLASS(body, name, *bases)
        if not _made_by(cls, body):
            raise violation(
                "forbidden_call",
                f"the class statement {name!r} did not make a class of the program (a base "
                "whose type returns something else); derive classes from your own classes, "
                "numpy's or none",
            )
        for base in type.__getattribute__(cls, "__mro__")[1:]:
            _refuse_numpy_base(name, base)
        program_classes.add(cls)
        return cls


def _refuse_numpy_base(name: Any, cls: type) -> None:
    """Refuse the class statement ``name`` when its base ``cls`` is or derives from a numpy
    array or scalar type."""
    if numpy_guards.numpy_base(cls) is not None:
        base = type.__getattribute__(cls, "__name__")  # the type the program named, for a base
        raise violation("forbidden_call", policy.numpy_subclass_message(str(name), base))


def _made_by(cls: Any, body: Any) -> bool:
    """Whether ``cls`` is the class that the ``class`` statement with ``body`` made: a type
    whose ``__module__`` and ``__qualname__`` are the body's (the program's)."""
    if not isinstance(cls, type) or not isinstance(body, types.FunctionType):
        return False
    module = body.__globals__.get("__name__")
    return type.__getattribute__(cls, "__module__") == module and (
        type.__getattribute__(cls, "__qualname__") == body.__qualname__
    )


class _AttributeGuard(_Builtin):
    """``obj`` when the program may set or delete its attribute ``name``, else a violation.

    The program may change what it made itself: instances of its own classes, those classes,
    its functions and arrays that are not shared. Everything else it can reach (modules,
    numpy's functions and ufuncs, cached objects such as ``np.finfo(float)``, the builtins) is
    shared by every namespace of a serving child, so an attribute left there would carry state
    from one call to the next.
    """

    __slots__ = ()
    label = "attribute guard"

    def __call__(self, obj: Any, name: str) -> Any:
        cls = type(obj)
        if cls in program_classes:
            return obj
        if cls in _ARRAY_TYPES and id(obj) not in numpy_guards.shared_arrays:
            return obj
        if isinstance(obj, type) and obj in program_classes:
            return obj
        if cls is types.FunctionType and obj.__code__.co_filename == policy.PROGRAM_FILENAME:
            return obj
        raise violation("forbidden_call", _shared_change_message(_describe(obj), name))


_ARRAY_TYPES = (numpy.ndarray, numpy_guards.ndarray)


def _describe(obj: Any) -> str:
    """How a refused attribute change names its object: ``ufunc 'sin'``, ``module 'math'``."""
    if isinstance(obj, types.ModuleType):
        return f"module {obj.__name__!r}"
    if isinstance(obj, _Builtin):
        return f"the builtin {obj.label}"
    if isinstance(obj, type):
        return f"class {obj.__qualname__!r}"
    label = type(obj).__name__
    own = getattr(obj, "__name__", None) if callable(obj) else None
    if not isinstance(own, str):
        return f"a {label} object"
    kind = "ufunc" if isinstance(obj, (numpy.ufunc, numpy_guards.Ufunc)) else "function"
    return f"{kind} {own!r}"


ATTRIBUTE_GUARD = "__sandbox_attribute_target__"
"""The builtin every attribute assignment or deletion of the program goes through
(:func:`compile_program`); a dunder name, so the program itself can never name it."""


class _GuardAttributeTargets(ast.NodeTransformer):
    """``obj.name = v``, ``obj.name += v`` and ``del obj.name`` (in any target position) become
    ``ATTRIBUTE_GUARD(obj, "name").name ...``: ``obj`` is evaluated once, as before."""

    def visit_Attribute(self, node: ast.Attribute) -> ast.AST:
        self.generic_visit(node)
        if isinstance(node.ctx, (ast.Store, ast.Del)):
            guard = ast.Call(
                func=ast.Name(ATTRIBUTE_GUARD, ast.Load()),
                args=[node.value, ast.Constant(node.attr)],
                keywords=[],
            )
            node.value = ast.copy_location(guard, node.value)
        return node


def compile_program(source: str, *, guard_attributes: bool) -> types.CodeType:
    """The program's code; with ``guard_attributes``, its attribute assignments and deletions
    go through :data:`ATTRIBUTE_GUARD`. Raises ``SyntaxError`` as ``compile`` does."""
    if not guard_attributes:
        return compile(source, policy.PROGRAM_FILENAME, "exec", dont_inherit=True)
    tree = ast.parse(source, policy.PROGRAM_FILENAME)
    tree = ast.fix_missing_locations(_GuardAttributeTargets().visit(tree))
    return compile(tree, policy.PROGRAM_FILENAME, "exec", dont_inherit=True)


RANDOM_SEED = 0
"""What numpy's global generator is seeded with before each namespace's top level runs."""


def new_namespace(env: Environment) -> tuple[dict[str, Any], contextvars.Context]:
    """A fresh, empty namespace for the program's top level and the context it and its calls
    run in; numpy's global generator reseeded (:data:`RANDOM_SEED`), so a program that draws
    from it gives the same values in every namespace, and numpy's caches emptied
    (:func:`.numpy_guards.reset_caches`)."""
    program_classes.clear()
    numpy_guards.reset_caches()
    numpy.random.seed(RANDOM_SEED)
    g = {"__builtins__": env.builtins, "__name__": "trajectory_program"}
    return g, env.context.copy()


class Environment:
    """What the worker prepares once (before forking) for every child."""

    def __init__(self) -> None:
        # numpy loads some modules lazily; the child cannot open files, so load them now
        for sub in ("linalg", "fft", "random", "polynomial", "ma", "lib.stride_tricks"):
            __import__(f"numpy.{sub}")
        numpy_guards.install_method_guards()
        numpy_guards.collect_caches()
        self.np = numpy
        self.libc: Any = ctypes.CDLL(None, use_errno=True)
        self.plan = isolation.IsolationPlan()
        self.allow_unguarded = False
        self.math_proxy = make_proxy(math, "math")
        self.numpy_proxy = make_proxy(numpy, "numpy")
        self.context = contextvars.copy_context()
        """numpy's default error and print settings, which every namespace starts from."""
        self.builtins: dict[str, Any] = {
            n: getattr(builtins, n) for n in policy.SAFE_BUILTIN_NAMES if hasattr(builtins, n)
        }
        self.builtins.update(
            __import__=self._import,
            __build_class__=_BuildClass(),
            print=_Print(),
            getattr=_GetAttr(),
            hasattr=_HasAttr(),
        )
        self.builtins[ATTRIBUTE_GUARD] = _AttributeGuard()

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


_DYNAMIC_REFUSED = frozenset({"format", "format_map"})
"""Attributes refused through getattr/hasattr only (the static check vets their direct use)."""


def _dynamic_attribute_reason(name: Any, fn: str, obj: Any) -> str | None:
    if type(name) is not str:  # a str subclass could lie to startswith() and ==
        raise violation(
            "forbidden_call",
            f"{fn}(): the attribute name must be a plain str, got {type(name).__name__}",
        )
    if name in _DYNAMIC_REFUSED:
        return f"access to attribute {name!r} through {fn}() is not allowed"
    if name in policy.MODULE_ONLY_ATTRIBUTES and not isinstance(obj, ModuleProxy):
        return policy.MODULE_ONLY_ATTRIBUTES[name]
    return policy.forbidden_attribute(name)


timer_fired = False
"""Whether the CPU timer fired since it was last armed: Python discards an exception raised
where it cannot propagate (code the garbage collector runs, such as a generator's
``finally``), so a caller that runs such code checks this flag afterwards."""


def arm(cpu_s: float) -> None:
    """Start the CPU timer: the program is interrupted with :class:`CpuTimeLimit` after
    ``cpu_s`` seconds of CPU (checked every 50 ms); :data:`timer_fired` is reset."""
    global timer_fired
    timer_fired = False
    signal.signal(signal.SIGPROF, _on_sigprof)
    signal.setitimer(signal.ITIMER_PROF, float(cpu_s), 0.05)


def disarm() -> None:
    """Stop the CPU timer."""
    signal.setitimer(signal.ITIMER_PROF, 0.0, 0.0)


def _on_sigprof(signum: int, frame: Any) -> None:
    global timer_fired
    timer_fired = True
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
