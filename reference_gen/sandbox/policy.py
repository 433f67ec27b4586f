"""The sandbox's policy, one module for the caller and the worker: what a program may use,
its limits, the error kinds, the shapes of a trajectory program's functions and the messages
that name a limit.

Standard library only: the worker (``python -s -P``, see :mod:`reference_gen.sandbox.worker`)
loads this file by its path, and the static check (:mod:`reference_gen.sandbox.static`), the
restricted environment (:mod:`reference_gen.sandbox.restricted`) and the reply decoding
(:mod:`reference_gen.sandbox.decode`) all read their tables and messages from here.
"""

from __future__ import annotations

import math
import sys
from collections.abc import AsyncIterator
from dataclasses import dataclass

# -------------------------------------------------------------------- what a program may use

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
        "get_bit_generator",
        "set_bit_generator",
        "set_default_printstyle",
        "ScalarType",
        "recarray",
        "nditer",
        "nested_iters",
        "from_dlpack",
    }
)
"""Other numpy names that are not math and are refused (``np.random``'s global bit generator
and ``np.polynomial.set_default_printstyle``, which writes a class attribute, included: every
namespace of a serving child shares them). Also refused, as routes to raw or uninitialised
memory: ``np.ScalarType`` (``memoryview`` is one of its types), ``np.recarray`` (an array over
any buffer), ``np.nditer`` / ``np.nested_iters`` (the outputs and write-only buffers they
allocate start uninitialised) and ``np.from_dlpack``."""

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

CLASS_METHOD_NAMES: frozenset[str] = frozenset({"__init__", "__call__"})
"""The special methods a function program (a reward program) may define, as a ``def`` directly
in a class body: the interpreter calls them only where the program itself constructs or calls
an instance. Every other name starting with ``__`` stays refused everywhere, and so does every
attribute starting with ``_`` (``obj.__init__``, ``A.__call__``, ``getattr(obj, "__init__")``)."""

CLASS_KEYWORDS_MESSAGE = (
    "a class statement may not take keywords (metaclass=...): the class it makes must be the "
    "program's own; write `class Name:` or `class Name(Base):`"
)
"""Why ``class C(metaclass=...)`` is refused, by the static check and in the child (a
metaclass could hand back a shared object, such as ``np.poly1d``, as the program's class)."""


def numpy_subclass_message(name: str, base: str) -> str:
    """Why the class ``name``, derived from numpy's ``base`` (an array or scalar type), is
    refused (by the static check and in the child)."""
    return (
        f"the class {name!r} derives from numpy's {base}: subclassing numpy's array and scalar "
        "types (np.ndarray, np.matrix, np.float64 ...) is not allowed (a subclass could "
        "misreport its dtype or shape to numpy's own code); keep the array in an attribute of "
        "a class of your own (self.x = np.asarray(x))"
    )


def _interpreter_attributes() -> frozenset[str]:
    """The public attribute names of this interpreter's frames, code objects, tracebacks,
    generators, coroutines and async generators that carry their type's prefix (``f_back``,
    ``co_code``, ``tb_frame``, ``gi_frame``, ``cr_await``, ``ag_frame`` ...)."""

    async def coroutine() -> None:
        pass

    async def async_generator() -> AsyncIterator[None]:
        yield None

    try:
        raise ValueError
    except ValueError as exc:
        traceback = exc.__traceback__
    coro, agen = coroutine(), async_generator()
    objects = [sys._getframe(), coroutine.__code__, traceback, (x for x in ()), coro, agen]
    names = frozenset(
        n
        for obj in objects
        for n in dir(obj)
        if n.startswith(("f_", "tb_", "gi_", "cr_", "ag_", "co_"))
    )
    coro.close()
    # the frame and traceback would pin the importing call stack (and whatever envs its frames
    # hold) in a reference cycle until a garbage collection
    objects.clear()
    del traceback
    return names | {"f_generator", "ag_suspended"}  # newer Pythons' names


INTERPRETER_ATTRIBUTES: frozenset[str] = _interpreter_attributes()
"""Frame, code, traceback, generator and coroutine attributes, refused everywhere
(``gen.gi_frame.f_globals`` reaches a module's globals). Only these real names, read from the
interpreter that imports this module (the caller's static check and the child that runs the
program alike): a program's own ``self.f_step`` or ``getattr(obj, "co_weight")`` is fine."""

FORBIDDEN_ATTRIBUTES: frozenset[str] = frozenset(
    {"mro", "ctypes", "cffi", "tofile", "dump", "dumps"}
    | {"func_globals", "func_code", "func_dict", "func_closure", "func_defaults"}
)
"""Cython functions (``np.random.seed``) expose their globals, attribute dict, closure and
defaults under these ``func_`` names."""

SAFE_BUILTIN_NAMES: tuple[str, ...] = (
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


RAW_MEMORY_ATTRIBUTES: dict[str, str] = {
    "data": (
        "access to attribute 'data' is not allowed: on an array it is the array's raw memory "
        "(a memoryview); index the array instead (x[...], x.copy()), and give attributes of "
        "your own another name"
    ),
    "tobytes": (
        "x.tobytes() is not allowed: it copies an array's raw memory (of an object array, its "
        "object pointers); use the values (x.tolist(), x.copy(), x.astype(float))"
    ),
}
"""Attributes refused on every object, with the reason: what an array exposes its raw memory
through (an object array's memory holds pointers a program could forge or read)."""

MODULE_ONLY_ATTRIBUTES: dict[str, str] = {
    "resize": (
        "x.resize(...) is not allowed (with refcheck=False it frees memory other arrays still "
        "use); use np.resize(x, shape) or build a new array"
    ),
}
"""Attributes a program may use only on the numpy module (``np.resize``, not the array
method), with the reason given elsewhere."""

REFUSED_KEYWORDS: dict[str, str] = {"refcheck": MODULE_ONLY_ATTRIBUTES["resize"]}
"""Keyword arguments refused in every call, with the reason."""

REFUSED_STORES: dict[str, str] = {
    "strides": (
        "setting an array's strides is not allowed (strides that do not fit its memory read "
        "outside it); make a new array (x[::2], x.reshape(...), np.ascontiguousarray(x))"
    ),
}
"""Attributes a program may read but not assign or delete, with the reason."""


def forbidden_attribute(name: str) -> str | None:
    """Why attribute ``name`` is off limits to programs, or ``None`` if it may be used: names
    starting with ``_``, :data:`INTERPRETER_ATTRIBUTES`, :data:`FORBIDDEN_ATTRIBUTES` and
    :data:`RAW_MEMORY_ATTRIBUTES`. The static check and the child's ``getattr`` / ``hasattr``
    both ask this."""
    if name in RAW_MEMORY_ATTRIBUTES:
        return RAW_MEMORY_ATTRIBUTES[name]
    if name.startswith("_") or name in INTERPRETER_ATTRIBUTES or name in FORBIDDEN_ATTRIBUTES:
        return (
            f"access to attribute {name!r} is not allowed (attributes starting with '_', "
            "interpreter internals such as frames and code objects (f_globals, gi_frame ...), "
            "and file IO methods are off limits to trajectory programs)"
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


# --------------------------------------------------------------------------- error kinds

ERROR_KINDS: tuple[str, ...] = (
    "syntax",  # the source does not parse
    "forbidden_import",  # imports something other than math / numpy
    "forbidden_call",  # open(), exec(), __import__ of a forbidden module, file/network access...
    "missing_function",  # a required function or constant is not defined
    "bad_constant",  # DURATION / CYCLIC / AERIAL has the wrong type or value
    "exception",  # the program raised while being sampled
    "timeout",  # CPU-time or wall-clock limit exceeded
    "memory",  # memory limit exceeded
    "bad_shape",  # a function returned the wrong shape
    "non_finite",  # a function returned NaN or inf
    "unreachable",  # inverse kinematics could not reach the requested foot positions
    "not_closed",  # a CYCLIC program whose pose at phi = 1 does not repeat phi = 0
    "discontinuity",  # a jump between neighbouring frames (a teleporting base or joint)
    "ambiguous_legs",  # both foot_positions and joint_positions are defined
    "wrong_robot",  # a Go2 program defines wheel_velocities (written for the Go2-W)
    "sandbox",  # the sandbox itself failed (worker crashed...)
)
"""The kinds of :class:`~reference_gen.sandbox.results.ProgramError`: one per way a program
can fail."""


# --------------------------------------------------------------------------- limits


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


MAX_PHASES = 100_000
"""Most phases one trajectory job samples."""
MAX_FUNCTION_REPLY = 1 << 20
"""Largest JSON a function job's value may take, bytes."""
MAX_ARRAY_BYTES = 256 << 20
"""Most bytes of arrays one function job carries."""
MAX_NAME = 64
"""Longest function, array or scalar name of a function job."""
META_MARGIN = 1 << 16
"""Room for the worker's meta JSON in front of the child's reply, bytes."""


def trajectory_reply_cap(phases: int) -> int:
    """Largest child reply to a trajectory job of ``phases`` samples, bytes (the worker kills a
    child that declares more; the caller adds :data:`META_MARGIN` for the worker's meta)."""
    return (1 << 20) + 8 * 40 * max(1, phases)


FUNCTION_REPLY_CAP = 2 * MAX_FUNCTION_REPLY + (1 << 16)
"""Largest child reply to a function job, bytes."""

MAX_CALL_REPLY = 64 << 20
"""Largest reply of one call of a serving child, bytes: the child answers a call whose value
would be longer with a ``bad_shape`` error (and keeps serving); the caller kills a child that
declares more, reading nothing."""


def relayed_cap(child_cap: int) -> int:
    """Largest worker reply the caller reads for a child reply of at most ``child_cap`` bytes:
    the two length words and the worker's meta come on top."""
    return child_cap + 16 + META_MARGIN


CHEAPER = "make it cheaper: no unbounded loops, closed-form functions of phi"
SMALLER = "do not build huge arrays or lists"


def mib(n: float) -> str:
    """``n`` bytes as whole MiB (``"1024 MiB"``)."""
    return f"{n / (1 << 20):.0f} MiB"


def cpu_limit_message(cpu_s: float, detail: str = "", *, advice: bool = True) -> str:
    """The program ran out of CPU time (``detail``: where, or how it was stopped)."""
    text = f"the program exceeded the CPU-time limit of {cpu_s:g} s{detail}"
    return f"{text}; {CHEAPER}" if advice else text


def memory_limit_message(memory_bytes: float, detail: str = "", *, advice: bool = True) -> str:
    """The program ran out of memory."""
    text = f"the program exceeded the memory limit of {mib(memory_bytes)}{detail}"
    return f"{text}; {SMALLER}" if advice else text


def top_level_cost_message(cpu_s: float, limit_s: float, call: str) -> str:
    """A served program's top level costs more CPU than ``limit_s`` (it runs before every
    call); ``call`` is how the message names the function: ``"f(ref)"``."""
    return (
        f"the program's top level takes {cpu_s * 1e3:.0f} ms of CPU and runs before every call "
        f"(each call gets a fresh namespace), more than the {limit_s * 1e3:g} ms allowed; keep "
        f"module-level code to imports, constants and small tables, and compute the rest inside "
        f"{call}"
    )


def wall_limit_message(wall_s: float, detail: str = "", *, subject: str = "the program") -> str:
    """``subject`` ran past the wall-clock limit (``detail``: what happened then)."""
    return f"{subject} exceeded the wall-clock limit of {wall_s:g} s{detail}"


# ------------------------------------------------------------------- the program's functions

MAX_DURATION_S = 60.0
"""Longest ``DURATION`` of a trajectory program, seconds."""
MIN_DURATION_S = 0.1
"""Shortest ``DURATION``, seconds: ``mimic_envs.references.MIN_DURATION_S``, the shortest
reference (kept literal: the sandbox child imports this module; a test checks they agree)."""

SHAPES: dict[str, tuple[tuple[int, ...], str]] = {
    "base_position": ((3,), "(x, y, z)"),
    "base_orientation": ((3,), "(roll, pitch, yaw)"),
    "foot_positions": ((4, 3), "4 rows (FL, FR, RL, RR) of (x, y, z)"),
    "joint_positions": ((12,), "12 joint angles"),
    "wheel_velocities": ((4,), "4 wheel velocities"),
}
"""Each trajectory function's value at one phase: its shape and how a message describes it."""

REQUIRED_TEXT = (
    "A trajectory program must define the functions base_position(phi) -> (x, y, z), "
    "base_orientation(phi) -> (roll, pitch, yaw), and foot_positions(phi) -> 4x3 (feet FL, FR, "
    "RL, RR in the base frame) or joint_positions(phi) -> 12 joint angles, optionally "
    "wheel_velocities(phi) -> 4 on wheeled robots, and the constants DURATION (seconds, "
    "0 < DURATION <= 60), CYCLIC (True/False) and AERIAL (True/False)."
)
"""The contract in one paragraph, appended to a ``missing_function`` error."""
