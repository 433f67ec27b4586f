"""Reward programs: the static rules against reading uninitialised memory.

A reward must be the same for the same ``s``, and uninitialised memory holds whatever an
earlier call left there. :mod:`reference_gen.eureka.reward_program`'s check refuses, with
these rules:

- ``np.ndarray`` / ``np.recarray`` named anywhere but as a type: the type ``isinstance``
  tests (a dotted name or a flat tuple of them) or a type annotation made only of dotted
  names, subscripts of them, tuples, lists, constants and ``|`` (``x: np.ndarray``,
  ``-> tuple[np.ndarray, dict[str, np.ndarray]]``). Python evaluates annotations when the
  ``def`` runs but stores them only where a dunder reaches them (``__annotations__``, refused);
  an annotation with anything else in it (``x: (t := np.ndarray)``) whitelists nothing.
- ``f(..., where=m)`` without ``out=``: a ufunc leaves the entries where ``m`` is False
  uninitialised. Trusted with ``where=`` are the names of :data:`TRUSTED_WHERE` (reductions,
  which mask what they reduce, ``np.add.reduce``, and ``np.copyto`` / ``np.putmask``, which
  write into an existing array) and the program's own functions and plain classes (their
  bodies are checked themselves): names every binding of which is a ``def`` or ``class``
  without decorators (``@wrap`` may hand back ``np.add``), a class only with the program's
  own plain classes as bases. A trusted name is trusted only while the program does not
  bind it itself: ``sum = np.add`` (or an argument, loop variable, import alias, ``del``
  called ``sum``) makes ``sum(x, 1.0, where=m)`` a refused call, and ``obj.sum = np.add``
  (or ``sum = ...``, a decorated ``def sum`` or a ``class sum`` in a class body) does the
  same for ``x.sum(..., where=m)``; binding these names without a ``where=`` call through
  them is fine.
- ``**`` unpacking in a call (it would hide a ``where=``).

``out=None``, ``out=...`` and ``out=(None,)`` count as no ``out=``. These rules give the
program a message before it runs; what makes uninitialised memory impossible whatever the
program writes (``o = None; np.add(x, 1, out=o, where=m)``) is the sandbox's numpy proxy
(``reference_gen.sandbox.numpy_guards``: zeros where numpy would leave garbage).

Each rule returns ``(message, line)`` or ``None``; the caller wraps it as a
``forbidden_construct``.
"""

from __future__ import annotations

import ast

__all__ = ["TRUSTED_WHERE", "UNINITIALISED", "MemoryRules", "uninitialised_name_problem"]

Problem = tuple[str, int | None]

UNINITIALISED = ("ndarray", "recarray")
"""Constructors that hand out uninitialised memory (what an earlier call left there)."""

WHERE_REDUCTIONS = frozenset({
    "sum", "mean", "max", "min", "prod", "any", "all", "amax", "amin", "std", "var",
    "nansum", "nanmean", "nanmax", "nanmin", "nanprod", "nanstd", "nanvar", "count_nonzero",
})  # fmt: skip
"""Functions whose ``where=`` leaves nothing uninitialised (it masks what they reduce)."""

TRUSTED_WHERE = WHERE_REDUCTIONS | {"reduce", "copyto", "putmask"}
"""Names whose ``where=`` is fine: reductions (``np.sum``, ``x.mean``, ``np.add.reduce``) and
the in-place writers ``np.copyto`` / ``np.putmask``."""


def uninitialised_name_problem(name: str, line: int | None) -> Problem | None:
    """``np.ndarray`` / ``np.recarray`` named outside a type position (called, aliased or
    subclassed, they hand out uninitialised memory)."""
    if name not in UNINITIALISED:
        return None
    return (
        f"`{name}(...)` returns uninitialised memory (whatever an earlier call left), so `{name}` "
        f"may be named only as the type isinstance() tests (isinstance(x, np.{name})) or in a "
        f"type annotation (x: np.{name}), not called, aliased or subclassed; use np.zeros(shape) "
        "or np.full(shape, value)",
        line,
    )


def _dotted_name(node: ast.AST) -> bool:
    """``name`` or ``a.b.name``: names and attribute lookups only."""
    while isinstance(node, ast.Attribute):
        node = node.value
    return isinstance(node, ast.Name)


def _isinstance_types(tree: ast.AST) -> set[int]:
    """Ids of the type names ``isinstance(x, ...)`` tests: its second argument when that is a
    dotted name (``np.ndarray``), or the direct elements of a tuple of those.

    Any other form (``(t := np.ndarray)``, a subscript, a call, a nested tuple) whitelists
    nothing: a walrus there would hand ``np.ndarray`` itself to the rest of the program."""
    found: set[int] = set()
    for node in ast.walk(tree):
        if not (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Name)
            and node.func.id == "isinstance"
            and len(node.args) == 2
        ):
            continue
        types = node.args[1]
        elements = types.elts if isinstance(types, ast.Tuple) else [types]
        found.update(id(e) for e in elements if _dotted_name(e))
    return found


def _plain_annotation(node: ast.AST) -> bool:
    """An annotation whose evaluation only looks names up: dotted names, subscripts of them,
    tuples, lists, constants and ``X | Y`` of those (no call, walrus, lambda, starred...)."""
    if isinstance(node, ast.Constant):
        return True
    if isinstance(node, (ast.Name, ast.Attribute)):
        return _dotted_name(node)
    if isinstance(node, ast.Subscript):
        return _dotted_name(node.value) and _plain_annotation(node.slice)
    if isinstance(node, (ast.Tuple, ast.List)):
        return all(_plain_annotation(e) for e in node.elts)
    if isinstance(node, ast.BinOp) and isinstance(node.op, ast.BitOr):
        return _plain_annotation(node.left) and _plain_annotation(node.right)
    return False


def _annotation_types(tree: ast.AST) -> set[int]:
    """Ids of every node of the plain annotations (arguments, returns, annotated
    assignments)."""
    found: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.arg):
            annotation = node.annotation
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            annotation = node.returns
        elif isinstance(node, ast.AnnAssign):
            annotation = node.annotation
        else:
            continue
        if annotation is not None and _plain_annotation(annotation):
            found.update(id(n) for n in ast.walk(annotation))
    return found


def _class_body_names(node: ast.ClassDef) -> set[str]:
    """Names a class body binds (its attributes), not counting what nested functions and
    classes bind. A plain ``def`` (no decorator) is not counted: the method it makes runs its
    own checked body. A decorated ``def`` (the decorator may hand back a ufunc) and a nested
    ``class`` (its bases may not be the program's own) are."""
    names: set[str] = set()
    todo: list[ast.AST] = list(node.body)
    while todo:
        n = todo.pop()
        if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            if n.decorator_list or isinstance(n, ast.ClassDef):
                names.add(n.name)
            continue
        if isinstance(n, ast.Lambda):
            continue
        if isinstance(n, ast.Name) and not isinstance(n.ctx, ast.Load):
            names.add(n.id)
        todo.extend(ast.iter_child_nodes(n))
    return names


Definition = ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef


def _own_names(definitions: dict[str, list[Definition]], untrusted: set[str]) -> set[str]:
    """The names every binding of which is a plain ``def`` or ``class`` of the program: no
    decorator, no class keyword, and only the program's own classes (by this same rule) as
    bases. ``untrusted`` names (bound some other way too) never are.

    Linear: a name that fails taints the classes that use it as a base, transitively. Classes
    that are each other's bases and fail nothing else stay trusted: by induction on the order
    the statements run in, every class object they make has only such classes as bases."""
    users: dict[str, list[str]] = {}  # base name -> classes using it as a base
    failed: list[str] = []
    for name, nodes in definitions.items():
        ok = name not in untrusted
        for node in nodes:
            ok = ok and not node.decorator_list
            if not isinstance(node, ast.ClassDef):
                continue
            ok = ok and not node.keywords
            for base in node.bases:
                bases = definitions.get(base.id, []) if isinstance(base, ast.Name) else []
                if bases and all(isinstance(n, ast.ClassDef) for n in bases):
                    users.setdefault(base.id, []).append(name)
                else:
                    ok = False
        if not ok:
            failed.append(name)
    tainted = set(failed)
    while failed:
        for user in users.pop(failed.pop(), []):
            if user not in tainted:
                tainted.add(user)
                failed.append(user)
    return definitions.keys() - tainted


def _no_array(node: ast.AST) -> bool:
    """``None``, ``...`` or a tuple of them: an ``out=`` that gives the ufunc no array."""
    if isinstance(node, ast.Tuple):
        return all(_no_array(e) for e in node.elts)
    return isinstance(node, ast.Constant) and (node.value is None or node.value is Ellipsis)


class MemoryRules:
    """The uninitialised-memory rules of one program, with what they need from its whole
    tree: the nodes in type positions, and the names the program binds (and how)."""

    def __init__(self, tree: ast.AST) -> None:
        self.type_names = _isinstance_types(tree) | _annotation_types(tree)
        defined: dict[str, list[Definition]] = {}  # bound by def / class (every one)
        self.bound: dict[str, int] = {}  # bound otherwise: name -> first line
        self.bound_attributes: dict[str, int] = {}  # obj.name = ... or a class-body name
        trusted_imports: set[str] = set()  # from numpy import sum [as total]
        for node in ast.walk(tree):
            line = getattr(node, "lineno", None) or 0
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                defined.setdefault(node.name, []).append(node)
                if isinstance(node, ast.ClassDef):
                    for name in _class_body_names(node):
                        self.bound_attributes.setdefault(name, line)
            elif isinstance(node, ast.Name) and not isinstance(node.ctx, ast.Load):
                self.bound.setdefault(node.id, line)
            elif isinstance(node, ast.Attribute) and not isinstance(node.ctx, ast.Load):
                self.bound_attributes.setdefault(node.attr, line)
            elif isinstance(node, ast.arg):
                self.bound.setdefault(node.arg, line)
            elif isinstance(node, (ast.ExceptHandler, ast.MatchAs, ast.MatchStar)) and node.name:
                self.bound.setdefault(node.name, line)
            elif isinstance(node, ast.MatchMapping) and node.rest:
                self.bound.setdefault(node.rest, line)
            elif isinstance(node, (ast.Import, ast.ImportFrom)):
                numpy_from = isinstance(node, ast.ImportFrom) and node.module == "numpy"
                for a in node.names:
                    name = a.asname or a.name.partition(".")[0]
                    if numpy_from and not node.level and a.name in TRUSTED_WHERE:
                        trusted_imports.add(name)
                    else:
                        self.bound.setdefault(name, node.lineno)
        self.trusted_names = (TRUSTED_WHERE | trusted_imports) - defined.keys()
        self.own = _own_names(defined, self.bound.keys() | trusted_imports)

    def name_problem(self, node: ast.Name | ast.Attribute) -> Problem | None:
        """``np.ndarray`` / ``np.recarray`` outside a type position."""
        if id(node) in self.type_names:
            return None
        name = node.id if isinstance(node, ast.Name) else node.attr
        return uninitialised_name_problem(name, getattr(node, "lineno", None))

    def call_problem(self, node: ast.Call) -> Problem | None:
        """``**`` unpacking, or ``where=`` without ``out=`` on a call not trusted with it."""
        if any(k.arg is None for k in node.keywords):
            return (
                "`**` unpacking in a call is not allowed in a reward program: pass keyword "
                "arguments by name (np.add(a, b, out=out, where=mask))",
                node.lineno,
            )
        keywords = {k.arg for k in node.keywords if not _no_array(k.value)}  # out=None: no out
        if "where" not in keywords or "out" in keywords:
            return None
        f = node.func
        if isinstance(f, ast.Name):
            name, rebound = f.id, self.bound.get(f.id)
            if name in self.own or (name in self.trusted_names and rebound is None):
                return None
        elif isinstance(f, ast.Attribute):
            name, rebound = f.attr, self.bound_attributes.get(f.attr)
            if name in TRUSTED_WHERE and rebound is None:
                return None
        else:
            name, rebound = "", None
        shown = f"`{name}(..., where=...)`" if name else "a call with `where=`"
        why = (
            f"the program binds `{name}` itself (line {rebound}), so it may name a ufunc, and "
            if rebound is not None and name in TRUSTED_WHERE | self.trusted_names
            else ""
        )
        return (
            f"{shown} without `out=`: {why}a ufunc's where= leaves the entries where the "
            "condition is False uninitialised (whatever an earlier call left); pass "
            "out=np.zeros_like(x), or use np.where(condition, a, b) (reductions such as "
            "np.sum(x, where=m) and np.add.reduce, np.copyto and the program's own functions, "
            "called by name, may take where= as long as the program neither rebinds nor "
            "decorates the name)",
            node.lineno,
        )
