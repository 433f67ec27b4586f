"""The sandbox's static check: what a program may name, read in the caller without running it.

One pass over the AST (linear in the program's size), bounded: at most :data:`MAX_NODES`
nodes, attribute chains of at most :data:`MAX_ATTRIBUTE_CHAIN` links, and
:data:`TIME_LIMIT_S` seconds in all. Refused, each with a message the repair loop can act on:

- imports other than ``math`` and numpy's math modules, relative imports;
- builtins such as ``eval``, ``exec``, ``open``, ``__import__``, ``globals``, ``setattr``;
- any identifier starting with ``__`` (except ``__name__``) wherever it appears: names,
  function, class and argument names, keywords, import aliases, ``except ... as``, match
  captures and ``__match_args__``, ``global`` / ``nonlocal`` -- so no class can define
  ``__array_interface__``, ``__array_struct__``, ``__array_priority__``, ``__getattr__`` ...
  A function program may define ``__init__`` and ``__call__``
  (:data:`~reference_gen.sandbox.policy.CLASS_METHOD_NAMES`) as a ``def`` directly in a class
  body, and nowhere else (``check_source(..., methods=...)``);
- attributes starting with ``_``, frame / code / traceback / generator / coroutine attributes
  (``gi_frame``, ``f_globals``, ``co_code`` ...: the real names,
  :data:`~reference_gen.sandbox.policy.INTERPRETER_ATTRIBUTES`, so a program's own
  ``self.f_step`` is fine), ``.ctypes``, ``.tofile``, ``.data`` and ``.tobytes`` (an array's
  raw memory), numpy's file IO and non-math parts (``np.save``, ``np.lib``, ``np.ctypeslib``,
  ``np.ScalarType``, ``np.recarray``, ``np.nditer`` ...), also as ``getattr(x, "...")``;
- memory-unsafe array use: assigning ``.strides``, the ``x.resize`` method (only
  ``np.resize``) and a ``refcheck=`` keyword;
- keywords in a ``class`` statement (``class C(metaclass=M)``): a metaclass could hand back a
  shared object (``np.poly1d``) as the program's class;
- a class derived from a numpy array or scalar type (``class M(np.matrix)``): it could
  misreport its ``dtype`` or ``shape`` to numpy's own code (the child refuses it whatever the
  base is called);
- ``str.format`` / ``format_map`` except called directly on a string literal whose fields have
  no attribute or index part (``"{0.__class__}".format(x)`` would read attributes without
  going through any check).

This is defence in depth and a source of good error messages; what confines a program that
gets past it is the OS layer of :mod:`reference_gen.sandbox.isolation`.
"""

from __future__ import annotations

import ast
import functools
import string
import time
import warnings
from typing import Any

from reference_gen.sandbox import policy, python_source
from reference_gen.sandbox.results import ProgramError

MAX_NODES = 400_000
"""Most AST nodes a program may have (a 200 kB program of short statements has ~150 000)."""
MAX_ATTRIBUTE_CHAIN = 64
"""Longest ``a.b.c...`` chain accepted."""
TIME_LIMIT_S = 2.0
"""CPU-time budget of the checks after parsing (parsing is linear and not interruptible)."""

_FORMAT_METHODS = frozenset({"format", "format_map"})


_ALLOWED_DUNDER_NAMES = frozenset({"__name__"})


def _forbidden_identifier(name: str | None, what: str, line: int | None) -> ProgramError | None:
    if name is None or not name.startswith("__") or name in _ALLOWED_DUNDER_NAMES:
        return None
    return ProgramError(
        "forbidden_call",
        f"the {what} {name!r} is not allowed (names starting with '__', such as special "
        "methods and interpreter internals, are off limits to trajectory programs)",
        line,
    )


def _check_import(name: str, line: int) -> ProgramError | None:
    top, _, rest = name.partition(".")
    if top not in policy.ALLOWED_MODULES:
        return ProgramError(
            "forbidden_import",
            f"import of {name!r} is not allowed: trajectory programs may import only math and "
            "numpy (`import math`, `import numpy as np`); they have no file, network or "
            "process access",
            line,
        )
    if top == "math" and rest:
        return ProgramError(
            "forbidden_import", f"{name!r} is not a module; use `import math`", line
        )
    if top == "numpy" and rest and rest not in policy.ALLOWED_NUMPY_SUBMODULES:
        reason = policy.forbidden_numpy_name(rest)
        return ProgramError(
            "forbidden_import",
            f"import of {name!r} is not allowed"
            + (f" ({reason})" if reason else "")
            + ": of numpy only its math modules may be imported ("
            + ", ".join(f"numpy.{m}" for m in sorted(policy.ALLOWED_NUMPY_SUBMODULES))
            + ")",
            line,
        )
    return None


def _import_errors(node: ast.Import | ast.ImportFrom) -> list[ProgramError]:
    line = node.lineno
    errors: list[ProgramError] = []
    for a in node.names:
        err = _forbidden_identifier(a.asname, "import alias", line)
        if err:
            errors.append(err)
    if isinstance(node, ast.Import):
        errors += [e for a in node.names if (e := _check_import(a.name, line))]
        return errors
    if node.level:
        return errors + [
            ProgramError(
                "forbidden_import",
                "relative imports are not allowed: trajectory programs may import only math "
                "and numpy",
                line,
            )
        ]
    module = node.module or ""
    err = _check_import(module, line)
    if err:
        return errors + [err]
    for a in node.names:
        if a.name == "*":
            continue
        if a.name.startswith("_"):
            errors.append(
                ProgramError(
                    "forbidden_import",
                    f"`from {module} import {a.name}` is not allowed: names starting with '_' "
                    "are off limits",
                    line,
                )
            )
        elif module.startswith("numpy"):
            rel = module.partition(".")[2]
            reason = policy.forbidden_numpy_name(f"{rel}.{a.name}" if rel else a.name)
            if reason:
                errors.append(ProgramError("forbidden_call", reason, line))
    return errors


def _format_fields_problem(template: str) -> str | None:
    """Why a ``str.format`` template is refused (an attribute or index field), or ``None``."""
    try:
        parsed = list(string.Formatter().parse(template))
    except ValueError:
        return None  # the call fails at run time with a clear ValueError
    for _, field, spec, _ in parsed:
        if field and ("." in field or "[" in field):
            return (
                f"the format field {{{field}}} reads an attribute or an item, which is not "
                "allowed; format plain values: '{}'.format(x.attr) or an f-string"
            )
        if spec and "{" in spec:  # a nested field: {0:{1.x}}
            problem = _format_fields_problem(spec)
            if problem:
                return problem
    return None


_INERT = frozenset(
    {ast.Constant, ast.BinOp, ast.UnaryOp, ast.Compare, ast.Subscript, ast.Assign, ast.Expr,
     ast.Return, ast.Tuple, ast.List, ast.BoolOp, ast.If, ast.For, ast.While, ast.AugAssign,
     ast.Add, ast.Sub, ast.Mult, ast.Div, ast.Pow, ast.USub, ast.Slice, ast.IfExp, ast.Dict,
     ast.arguments, ast.Module, ast.Lt, ast.Gt, ast.Eq, ast.LtE, ast.GtE, ast.Mod, ast.FloorDiv}
)  # fmt: skip
"""Node types with nothing to check themselves (their children are still visited)."""


class _Checker:
    """One pass over the tree, breadth first (parents before children)."""

    def __init__(self, aliases: dict[str, str], methods: set[int]) -> None:
        self.aliases = aliases
        self.methods = methods  # ids of the allowed special-method definitions
        self.found: list[tuple[tuple[int, int, int], ProgramError]] = []
        self.inner: set[int] = set()  # ids of Attribute nodes that are the value of another
        self.format_ok: set[int] = set()  # ids of `.format` attributes vetted at their call

    def add(self, node: ast.AST, err: ProgramError | None) -> None:
        if err is not None:
            pos = (
                getattr(node, "lineno", 0) or 0,
                getattr(node, "col_offset", 0) or 0,
                getattr(node, "end_col_offset", 0) or 0,
            )
            self.found.append((pos, err))

    def visit(self, node: ast.AST) -> None:
        if type(node) in _INERT:
            return
        line = getattr(node, "lineno", None)
        if isinstance(node, ast.Name):
            if isinstance(node.ctx, ast.Load) and node.id in policy.FORBIDDEN_NAMES:
                self.add(
                    node, ProgramError("forbidden_call", policy.FORBIDDEN_NAMES[node.id], line)
                )
            else:
                self.add(node, _forbidden_identifier(node.id, "name", line))
        elif isinstance(node, ast.Attribute):
            self.attribute(node, line)
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            what = "class name" if isinstance(node, ast.ClassDef) else "function name"
            if id(node) not in self.methods:
                self.add(node, _forbidden_identifier(node.name, what, line))
            if isinstance(node, ast.ClassDef) and node.keywords:
                self.add(node, ProgramError("forbidden_call", policy.CLASS_KEYWORDS_MESSAGE, line))
        elif isinstance(node, ast.arg):
            self.add(node, _forbidden_identifier(node.arg, "argument name", line))
        elif isinstance(node, ast.keyword):
            self.add(node, _forbidden_identifier(node.arg, "keyword argument", line))
            if node.arg in policy.REFUSED_KEYWORDS:
                reason = policy.REFUSED_KEYWORDS[node.arg]
                self.add(node, ProgramError("forbidden_call", reason, line))
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            for err in _import_errors(node):
                self.add(node, err)
        elif isinstance(node, ast.ExceptHandler):
            self.add(node, _forbidden_identifier(node.name, "exception name", line))
        elif isinstance(node, (ast.Global, ast.Nonlocal)):
            for n in node.names:
                self.add(node, _forbidden_identifier(n, "name", line))
        elif isinstance(node, (ast.MatchAs, ast.MatchStar)):
            self.add(node, _forbidden_identifier(node.name, "match capture", line))
        elif isinstance(node, ast.MatchMapping):
            self.add(node, _forbidden_identifier(node.rest, "match capture", line))
        elif isinstance(node, ast.MatchClass):
            for attr in node.kwd_attrs:
                reason = policy.forbidden_attribute(attr)
                self.add(node, ProgramError("forbidden_call", reason, line) if reason else None)
        elif isinstance(node, ast.Call):
            self.call(node, line)

    def attribute(self, node: ast.Attribute, line: int | None) -> None:
        if isinstance(node.value, ast.Attribute):
            self.inner.add(id(node.value))
        reason = policy.forbidden_attribute(node.attr) or self.misused_attribute(node)
        if reason:
            self.add(node, ProgramError("forbidden_call", reason, line))
            return
        if node.attr in _FORMAT_METHODS and id(node) not in self.format_ok:
            self.add(
                node,
                ProgramError(
                    "forbidden_call",
                    f".{node.attr} is only allowed called directly on a string literal "
                    '("{:.3f}".format(x)); use an f-string',
                    line,
                ),
            )
            return
        if id(node) in self.inner:
            return  # the outermost attribute of the chain checks the whole chain
        depth, base = 1, node.value
        while isinstance(base, ast.Attribute):
            depth += 1
            if depth > MAX_ATTRIBUTE_CHAIN:
                self.add(
                    node,
                    ProgramError(
                        "syntax",
                        f"an attribute chain longer than {MAX_ATTRIBUTE_CHAIN} links is not "
                        "accepted; name intermediate results",
                        line,
                    ),
                )
                return
            base = base.value
        if isinstance(base, ast.Name) and base.id in self.aliases:
            parts: list[str] = []
            cur: ast.AST = node
            while isinstance(cur, ast.Attribute):
                parts.append(cur.attr)
                cur = cur.value
            prefix = self.aliases[base.id]
            rel = ".".join(reversed(parts))
            reason = policy.forbidden_numpy_name(f"{prefix}.{rel}" if prefix else rel)
            if reason:
                self.add(node, ProgramError("forbidden_call", reason, line))

    def misused_attribute(self, node: ast.Attribute) -> str | None:
        """Why an attribute allowed to read is refused here: assigned or deleted when it may
        only be read (``x.strides = ...``), or named on anything but the numpy module when it
        may only be used there (``x.resize``, not ``np.resize``)."""
        if not isinstance(node.ctx, ast.Load) and node.attr in policy.REFUSED_STORES:
            return policy.REFUSED_STORES[node.attr]
        if node.attr in policy.MODULE_ONLY_ATTRIBUTES:
            base = node.value
            if not (isinstance(base, ast.Name) and self.aliases.get(base.id) == ""):
                return policy.MODULE_ONLY_ATTRIBUTES[node.attr]
        return None

    def call(self, node: ast.Call, line: int | None) -> None:
        f = node.func
        if (
            isinstance(f, ast.Attribute)
            and f.attr in _FORMAT_METHODS
            and isinstance(f.value, ast.Constant)
            and isinstance(f.value.value, str)
        ):
            self.format_ok.add(id(f))
            problem = _format_fields_problem(f.value.value)
            if problem:
                self.add(node, ProgramError("forbidden_call", problem, line))
        if (
            isinstance(f, ast.Name)
            and f.id in ("getattr", "hasattr")
            and len(node.args) >= 2
            and isinstance(node.args[1], ast.Constant)
            and isinstance(node.args[1].value, str)
        ):
            reason = policy.forbidden_attribute(node.args[1].value)
            if reason:
                self.add(node, ProgramError("forbidden_call", f"{f.id}(): {reason}", line))


def _nodes(tree: ast.AST) -> list[ast.AST] | None:
    """Every node of ``tree`` breadth first (parents before children; the shared
    ``Load``/``Store`` context nodes left out), or ``None`` past :data:`MAX_NODES`."""
    out = [tree]
    node_type, context = ast.AST, ast.expr_context
    i = 0
    while i < len(out):
        node = out[i]
        i += 1
        for name in node._fields:
            v = getattr(node, name, None)
            if type(v) is list:
                out.extend(x for x in v if isinstance(x, node_type))
            elif isinstance(v, node_type) and not isinstance(v, context):
                out.append(v)
        if len(out) > MAX_NODES:
            return None
    return out


def _numpy_aliases(nodes: list[ast.AST]) -> dict[str, str]:
    aliases: dict[str, str] = {}
    for node in nodes:
        if isinstance(node, ast.Import):
            for a in node.names:
                top, _, rest = a.name.partition(".")
                if top == "numpy":
                    if a.asname:
                        aliases[a.asname] = rest
                    else:
                        aliases["numpy"] = ""
        elif isinstance(node, ast.ImportFrom) and node.module == "numpy" and node.level == 0:
            for a in node.names:
                if a.name in policy.ALLOWED_NUMPY_SUBMODULES:
                    aliases[a.asname or a.name] = a.name
    return aliases


@functools.cache
def _numpy_array_types() -> frozenset[str]:
    """The names of numpy's array and scalar types (``ndarray``, ``matrix``, ``float64`` ...)
    a program could name as ``np.<name>``."""
    import numpy

    names = set()
    for name in dir(numpy):
        if name.startswith("_") or policy.forbidden_numpy_name(name) is not None:
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            value = getattr(numpy, name, None)
        if isinstance(value, type) and issubclass(value, (numpy.ndarray, numpy.generic)):
            names.add(name)
    return frozenset(names)


def numpy_subclass_problems(nodes: list[ast.AST]) -> list[tuple[ast.expr, str]]:
    """The bases of the ``class`` statements among ``nodes`` that name a numpy array or scalar
    type (``np.ndarray``, ``numpy.matrix``, ``matrix`` from ``from numpy import matrix``), each
    with the message. The child refuses any such class however its base is named; this gives
    the message before the program runs."""
    numpy_names = {a for a, rel in _numpy_aliases(nodes).items() if rel == ""}
    imported: dict[str, str] = {}  # from numpy import matrix as M -> {"M": "matrix"}
    for node in nodes:
        if isinstance(node, ast.ImportFrom) and node.module == "numpy" and not node.level:
            imported.update((a.asname or a.name, a.name) for a in node.names)
    found = []
    for node in nodes:
        if not isinstance(node, ast.ClassDef):
            continue
        for base in node.bases:
            name = None
            if isinstance(base, ast.Attribute) and isinstance(base.value, ast.Name):
                name = base.attr if base.value.id in numpy_names else None
            elif isinstance(base, ast.Name):
                name = imported.get(base.id)
            if name in _numpy_array_types():
                found.append((base, policy.numpy_subclass_message(node.name, name)))
                break
    return found


def _parse(source: Any, max_source_bytes: int) -> tuple[ProgramError | None, ast.AST | None]:
    if not isinstance(source, str):
        return ProgramError(
            "syntax", f"the program must be Python source text, got {type(source).__name__}"
        ), None
    size = len(source.encode("utf-8", errors="replace"))
    if size > max_source_bytes:
        return ProgramError(
            "syntax",
            f"the program is {size} bytes long, more than the limit of {max_source_bytes} "
            "bytes; write it more compactly (loops and helper functions instead of tables)",
        ), None
    try:
        return None, python_source.parse(source, policy.PROGRAM_FILENAME)
    except SyntaxError as exc:
        text = (exc.text or "").strip()
        msg = f"SyntaxError: {exc.msg}"
        if exc.lineno:
            msg += f" at line {exc.lineno}" + (f": `{text}`" if text else "")
        return ProgramError("syntax", msg, exc.lineno), None
    except (ValueError, RecursionError, MemoryError, OverflowError) as exc:
        return ProgramError(
            "syntax",
            f"the program could not be parsed ({type(exc).__name__}: {exc}); nest less deeply",
        ), None


def class_methods(nodes: list[ast.AST], names: frozenset[str]) -> set[int]:
    """Ids of the ``def`` statements named in ``names`` that stand directly in a class body (not
    nested in an ``if``, a function or anything else; ``async def`` not included)."""
    return {
        id(stmt)
        for node in nodes
        if isinstance(node, ast.ClassDef)
        for stmt in node.body
        if type(stmt) is ast.FunctionDef and stmt.name in names
    }


def check_source(
    source: Any, max_source_bytes: int, *, methods: frozenset[str] = frozenset()
) -> tuple[ProgramError | None, ast.AST | None]:
    """The first problem of ``source`` (or ``None``) and its tree (``None`` if it did not
    parse). Linear in the size of the program and bounded in time. ``methods``: special
    method names a class body may define (a function program's
    :data:`~reference_gen.sandbox.policy.CLASS_METHOD_NAMES`; none for a trajectory program)."""
    error, tree = _parse(source, max_source_bytes)
    if error is not None or tree is None:
        return error, None
    t0 = time.thread_time()  # CPU time: a loaded machine must not refuse honest programs
    nodes = _nodes(tree)
    if nodes is None:
        return ProgramError(
            "syntax",
            f"the program has more than {MAX_NODES} syntax nodes; write it more compactly",
        ), tree
    checker = _Checker(_numpy_aliases(nodes), class_methods(nodes, methods))
    for i, node in enumerate(nodes):
        if i % 4096 == 0 and time.thread_time() - t0 > TIME_LIMIT_S:
            return ProgramError(
                "syntax",
                f"checking the program took more than {TIME_LIMIT_S:g} s; write it more simply",
            ), tree
        checker.visit(node)
    for node, message in numpy_subclass_problems(nodes):
        checker.add(node, ProgramError("forbidden_call", message, node.lineno))
    if not checker.found:
        return None, tree
    checker.found.sort(key=lambda item: item[0])
    first = checker.found[0][1]
    others = sorted({e.line for _, e in checker.found[1:] if e.line and e.line != first.line})
    if others:
        first = ProgramError(
            first.kind,
            first.message + f" (similar problems at line(s) {', '.join(map(str, others[:10]))})",
            first.line,
        )
    return first, tree


def definition_lines(tree: ast.AST | None) -> dict[str, int]:
    """Line of each top-level ``def`` / assignment, to point errors at constants."""
    lines: dict[str, int] = {}
    if not isinstance(tree, ast.Module):
        return lines
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            lines.setdefault(node.name, node.lineno)
        elif isinstance(node, ast.Assign):
            for t in node.targets:
                if isinstance(t, ast.Name):
                    lines[t.id] = node.lineno
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            lines[node.target.id] = node.lineno
    return lines
