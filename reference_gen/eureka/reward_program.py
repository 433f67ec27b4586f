"""Reward programs: the contract and the static check.

A reward program is Python source that defines ::

    def compute_reward(s):
        ...
        return reward, components

where ``s`` is a read-only :class:`~reference_gen.eureka.step_view.StepView` of N robots (fields
are attributes: ``s.base_lin_vel_b[:, 0]``), ``reward`` is an array of shape (N,) and
``components`` a dict of named arrays of shape (N,), the interpretable terms Eureka's reward
reflection reports on. **The components must sum to the reward** (within 1e-6 per robot): Eureka's
reward functions do this by convention, and here it is checked, so that the reflection's
per-component statistics account for the whole reward. A program may import only ``math``,
``numpy`` and ``numpy.linalg`` (``np.random`` is refused); it must be a deterministic function
of ``s`` (no state kept between calls, no random draws): rollouts are scored in one call over
all steps, and the same seed and actions must give the same rewards.

:func:`static_problems` checks a program without running it: syntax, imports, forbidden
builtins (``open``, ``exec``, ``eval``, ``compile``, ``__import__``, ``globals``, ``locals``,
``vars``, ``setattr``, ``delattr``, ``input``, ``breakpoint``, ``hash``, ``id``, ...),
``getattr`` / ``hasattr`` on names built at run time, dunder names, dunder and private
(``_``-prefixed) attributes (``_gauss`` is a fine helper name; a class may define
``__init__`` and ``__call__``, as a ``def`` in its body; nothing may read them as attributes;
a ``class`` statement takes no keywords such as ``metaclass=``), the interpreter's frame and
code attributes, ``np.ndarray`` / ``np.recarray`` anywhere but as a type (``isinstance``'s,
or in an annotation: they hand out uninitialised memory), a ufunc's ``where=`` without
``out=``, ``**`` unpacking in a call (:mod:`~reference_gen.eureka.reward_memory_rules` says
exactly which), a class derived from a numpy array or scalar type (``class M(np.matrix)``),
and a top-level ``compute_reward(s)``.
:func:`~reference_gen.eureka.reward_output.check_output` checks what a call returned. Every
problem is a :class:`RewardProgramError` whose message names the construct and is written to be
fed back to the reward-writer LLM. Running a program is
:mod:`reference_gen.eureka.reward_runner`'s job; :func:`validate_reward_program` (there) does
both.
"""

from __future__ import annotations

import ast
from typing import Any

from reference_gen.eureka import reward_memory_rules as memory
from reference_gen.sandbox import policy, python_source, static
from reference_gen.sandbox.policy import CLASS_KEYWORDS_MESSAGE, CLASS_METHOD_NAMES
from reference_gen.sandbox.results import printable

__all__ = [
    "ENTRY",
    "ERROR_KINDS",
    "FUNCTION",
    "SUM_TOLERANCE",
    "RewardProgramError",
    "static_problems",
]

FUNCTION = "compute_reward"
"""The function a reward program defines."""

ENTRY = "eureka_reward_entry"
"""The sandbox entry point appended to every program (:func:`wrap_source`); reserved."""

_RECORD_CLASS = "EurekaStepRecord"
"""The plain class whose instance carries the fields into the program; reserved."""

SUM_TOLERANCE = 1e-6
"""Largest allowed |sum of components - reward| per robot."""

ERROR_KINDS: tuple[str, ...] = (
    "syntax",  # does not parse, or is too long
    "forbidden_import",  # imports something other than math / numpy / numpy.linalg
    "forbidden_construct",  # open, exec, eval, __import__, dunder access, dynamic getattr...
    "missing_function",  # no top-level compute_reward(s)
    "runtime",  # raised while computing a reward
    "non_finite",  # returned NaN or inf
    "shape",  # returned something of the wrong structure or shape
    "sum_mismatch",  # the components do not sum to the reward
    "nondeterministic",  # the same step gave different rewards (validation's repeated calls)
    "timeout",  # CPU or wall-clock limit
    "memory",  # memory limit
    "sandbox",  # the sandbox itself failed
)

_ALLOWED_IMPORTS = frozenset({"math", "numpy", "numpy.linalg"})
_FORBIDDEN_BUILTINS: dict[str, str] = {
    "open": "open() is not available: reward programs have no file access",
    "exec": "exec() is not available: write the computation directly",
    "eval": "eval() is not available: write the computation directly",
    "compile": "compile() is not available: write the computation directly",
    "__import__": "__import__() is not available: use `import numpy as np` / `import math`",
    "globals": "globals() is not available: pass values as arguments or use module constants",
    "locals": "locals() is not available: use the local variables by name",
    "vars": "vars() is not available: read attributes by name (obj.weight)",
    "setattr": "setattr() is not available: assign to local variables instead",
    "delattr": "delattr() is not available: keep the attribute, or use a dict and `del d[key]`",
    "input": "input() is not available: reward programs cannot read input",
    "breakpoint": "breakpoint() is not available: remove the call",
    "exit": "exit() is not available: return (reward, components) instead",
    "quit": "quit() is not available: return (reward, components) instead",
    "help": "help() is not available: remove the call",
    "memoryview": "memoryview() is not available: index the array (x[i:j]) instead",
    "type": "type() is not available: use isinstance() (and another name for a variable "
    "called type)",
    "object": "object is not available: write `class C:` instead of `class C(object):`",
    "super": "super() is not available: subclasses cannot extend __init__ through super(); "
    "put the setup in one class (or call a plain helper method)",
    "hash": "hash() is not available in a reward program: the hash of a function or object "
    "changes from call to call, and a reward must be the same for the same s; use the values "
    "themselves (and another name for a variable called hash)",
    "id": "id() is not available in a reward program: an object's id changes from call to call, "
    "and a reward must be the same for the same s; compare values (and use another name for a "
    "variable called id)",
}
_FORBIDDEN_ATTRIBUTES = (
    frozenset({"mro", "ctypes", "tofile", "dump", "dumps"})
    | {"func_globals", "func_code", "func_dict", "func_closure", "func_defaults"}
    | policy.INTERPRETER_ATTRIBUTES  # f_globals, co_code, gi_frame ... (not f_step)
)
_NUMPY_IO = frozenset(
    {"load", "save", "savez", "savez_compressed", "loadtxt", "savetxt", "genfromtxt", "fromfile"}
    | {"fromregex", "memmap", "DataSource", "lib", "ctypeslib", "testing", "f2py", "distutils"}
)


MAX_COMPONENTS = 64
"""Most reward components a program may return (each is a TensorBoard curve and an info
entry; the isolated child refuses more before sending them)."""


class RewardProgramError(Exception):
    """A structured failure of a reward program, readable by a person and by an LLM.

    Attributes:
        kind: one of :data:`ERROR_KINDS`.
        message: what went wrong, naming the construct, and how to fix it.
        line: the program line it points at, when known.
        step: the control step (row of the rollout) where a run-time problem first showed,
            when known.
        component: the reward component involved, when known.
    """

    def __init__(
        self,
        kind: str,
        message: str,
        line: int | None = None,
        step: int | None = None,
        component: str | None = None,
    ) -> None:
        message = printable(str(message))
        super().__init__(kind, message)
        self.kind = kind
        self.message = message
        self.line = line
        self.step = step
        self.component = component

    def __str__(self) -> str:
        where = []
        if self.line is not None:
            where.append(f"line {self.line}")
        if self.step is not None:
            where.append(f"step {self.step}")
        return f"{self.kind}{' (' + ', '.join(where) + ')' if where else ''}: {self.message}"

    def __repr__(self) -> str:
        return (
            f"RewardProgramError({self.kind!r}, {self.message!r}, line={self.line}, "
            f"step={self.step})"
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON form: ``{"kind", "message", "line", "step", "component"}``."""
        return {
            "kind": self.kind,
            "message": self.message,
            "line": self.line,
            "step": self.step,
            "component": self.component,
        }

    def at_step(self, step: int | None) -> RewardProgramError:
        """A copy that names the control step."""
        return RewardProgramError(self.kind, self.message, self.line, step, self.component)


# --------------------------------------------------------------------------- static check


def _import_problem(name: str, line: int) -> RewardProgramError | None:
    if name in _ALLOWED_IMPORTS:
        return None
    return RewardProgramError(
        "forbidden_import",
        f"`import {name}` is not allowed: reward programs may import only math, numpy and "
        "numpy.linalg (`import numpy as np`); they have no file, network or process access",
        line,
    )


def _attribute_problem(attr: str, line: int | None) -> RewardProgramError | None:
    if attr == "random":
        return RewardProgramError(
            "forbidden_construct",
            "`np.random` is not available in a reward program: a reward is a deterministic "
            "function of the step view (the same s always gives the same reward); compute it "
            "from s's fields",
            line,
        )
    fix = "read the step view's public fields (s.base_pos, s.joint_vel, ...) and use numpy's math"
    if attr.startswith("__") and attr.endswith("__"):
        what = f"dunder attribute access `.{attr}`"
    elif attr.startswith("_"):
        what = f"private attribute access `.{attr}`"
        plain = attr.lstrip("_")
        fix = f"for your own object's attribute, rename it without the leading `_` (`.{plain}`)"
    elif attr in _FORBIDDEN_ATTRIBUTES:
        what = f"attribute access `.{attr}` (interpreter internals and file IO)"
    elif attr in _NUMPY_IO:
        what = f"`.{attr}` (numpy file IO and non-math modules)"
    else:
        return None
    return RewardProgramError(
        "forbidden_construct", f"{what} is not allowed in a reward program; {fix}", line
    )


def _call_problem(node: ast.Call) -> RewardProgramError | None:
    f = node.func
    if not (isinstance(f, ast.Name) and f.id in ("getattr", "hasattr")):
        return None
    name = node.args[1] if len(node.args) >= 2 else None
    if isinstance(name, ast.Constant) and isinstance(name.value, str):
        return _attribute_problem(name.value, node.lineno)
    return RewardProgramError(
        "forbidden_construct",
        f"{f.id}() with an attribute name built at run time is not allowed in a reward "
        f"program; write the attribute directly (s.base_pos) or use {f.id}(obj, 'name') with a "
        "literal name",
        node.lineno,
    )


def _node_problems(
    node: ast.AST, methods: set[int], rules: memory.MemoryRules
) -> list[RewardProgramError]:
    line = getattr(node, "lineno", None)
    out: list[RewardProgramError | None] = []
    found: list[tuple[str, int | None] | None] = []  # the uninitialised-memory rules'
    if isinstance(node, ast.Import):
        out += [_import_problem(a.name, node.lineno) for a in node.names]
    elif isinstance(node, ast.ImportFrom):
        module = "." * node.level + (node.module or "")
        problem = _import_problem(module, node.lineno)
        if problem is None and module == "numpy":
            # `from numpy import linalg` is fine; `from numpy import save` is file IO
            out += [_attribute_problem(a.name, node.lineno) for a in node.names]
            found += [memory.uninitialised_name_problem(a.name, node.lineno) for a in node.names]
        out.append(problem)
        out += [
            RewardProgramError(
                "forbidden_construct",
                f"`from {module} import {a.name}`: names starting with '_' are off limits",
                node.lineno,
            )
            for a in node.names
            if a.name.startswith("_")
        ]
    elif isinstance(node, ast.Name):
        if node.id in _FORBIDDEN_BUILTINS:
            out.append(
                RewardProgramError("forbidden_construct", _FORBIDDEN_BUILTINS[node.id], line)
            )
        elif node.id.startswith("__"):
            out.append(
                RewardProgramError(
                    "forbidden_construct",
                    f"the dunder name `{node.id}` is not allowed in a reward program "
                    "(interpreter internals are off limits)",
                    line,
                )
            )
        elif node.id in (ENTRY, _RECORD_CLASS):
            out.append(
                RewardProgramError(
                    "forbidden_construct", f"the name `{node.id}` is reserved; rename it", line
                )
            )
        else:
            found.append(rules.name_problem(node))
    elif isinstance(node, ast.Attribute):
        out.append(_attribute_problem(node.attr, line))
        found.append(rules.name_problem(node))
    elif isinstance(node, ast.Call):
        out.append(_call_problem(node))
        found.append(rules.call_problem(node))
    elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
        if isinstance(node, ast.ClassDef) and node.keywords:
            out.append(RewardProgramError("forbidden_construct", CLASS_KEYWORDS_MESSAGE, line))
        if id(node) in methods:
            pass
        elif node.name.startswith("__") or node.name in (ENTRY, _RECORD_CLASS):
            out.append(
                RewardProgramError(
                    "forbidden_construct",
                    f"defining `{node.name}` is not allowed in a reward program (dunder and "
                    "reserved names; a class may define only `__init__` and `__call__`); give "
                    "it a plain name",
                    line,
                )
            )
    elif isinstance(node, (ast.arg, ast.keyword)) and (node.arg or "").startswith("__"):
        what = "argument" if isinstance(node, ast.arg) else "keyword argument"
        out.append(
            RewardProgramError(
                "forbidden_construct",
                f"the {what} name `{node.arg}` is not allowed in a reward program (dunder "
                "names are off limits); give it a plain name",
                line,
            )
        )
    elif isinstance(node, (ast.Global, ast.Nonlocal)):
        out.append(
            RewardProgramError(
                "forbidden_construct",
                f"`{type(node).__name__.lower()}` is not allowed: a reward program keeps no "
                "state between calls; compute everything from `s`",
                line,
            )
        )
    out += [RewardProgramError("forbidden_construct", *p) for p in found if p is not None]
    return [p for p in out if p is not None]


def _entry_problem(tree: ast.Module) -> RewardProgramError | None:
    for node in tree.body:
        if isinstance(node, ast.FunctionDef) and node.name == FUNCTION:
            args = node.args
            positional = len(args.posonlyargs) + len(args.args)
            required = positional - len(args.defaults)
            if positional >= 1 and required <= 1:
                return None
            return RewardProgramError(
                "missing_function",
                f"{FUNCTION} must take exactly one argument, the step view: `def {FUNCTION}(s):`",
                node.lineno,
            )
    return RewardProgramError(
        "missing_function",
        f"the program does not define `def {FUNCTION}(s):` at top level; define it and return "
        "(reward, components): reward of shape (N,), components a dict of (N,) arrays that sum "
        "to the reward",
    )


def static_problems(source: Any, max_source_bytes: int = 100_000) -> list[RewardProgramError]:
    """Every problem of a reward program found without running it (empty: it may run).

    Checks the size, syntax, imports, forbidden builtins, dynamic ``getattr``, dunder and
    private names and attributes, ``global`` / ``nonlocal``, reserved names and the
    ``compute_reward(s)`` definition. Problems come in source order.
    """
    if not isinstance(source, str):
        return [
            RewardProgramError(
                "syntax", f"a reward program is Python source text, got {type(source).__name__}"
            )
        ]
    size = len(source.encode("utf-8", errors="replace"))
    if size > max_source_bytes:
        return [
            RewardProgramError(
                "syntax",
                f"the program is {size} bytes long, more than the limit of {max_source_bytes}",
            )
        ]
    try:
        tree = python_source.parse(source, "<reward program>")
    except SyntaxError as exc:
        text = (exc.text or "").strip()
        where = f" at line {exc.lineno}" + (f": `{text}`" if text else "") if exc.lineno else ""
        return [RewardProgramError("syntax", f"SyntaxError: {exc.msg}{where}", exc.lineno)]
    except (ValueError, RecursionError, MemoryError, OverflowError) as exc:
        return [RewardProgramError("syntax", f"the program could not be parsed: {exc}")]
    methods = static.class_methods(list(ast.walk(tree)), CLASS_METHOD_NAMES)
    rules = memory.MemoryRules(tree)
    found = [
        (tuple(getattr(node, a, 0) or 0 for a in ("lineno", "col_offset", "end_col_offset")), p)
        for node in ast.walk(tree)
        for p in _node_problems(node, methods, rules)
    ]
    for node, message in static.numpy_subclass_problems(list(ast.walk(tree))):
        where = (node.lineno, node.col_offset, node.end_col_offset or 0)
        found.append((where, RewardProgramError("forbidden_construct", message, node.lineno)))
    found.sort(key=lambda item: item[0])
    problems = [p for _, p in found]
    entry = _entry_problem(tree)
    if entry is not None:
        problems.append(entry)
    return problems


# --------------------------------------------------------------------------- entry point
