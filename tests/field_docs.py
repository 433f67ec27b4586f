"""Which fields of a dataclass have no attribute docstring (the string right below the field).

Attribute docstrings are not kept at run time, so the class source is parsed. Tests import this
module by name: ``tests/`` is on ``sys.path`` because of ``tests/conftest.py``.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import textwrap


def undocumented_fields(cls: type) -> list[str]:
    """Names of the dataclass fields of ``cls`` with no docstring right after their definition.

    A field is documented by a string literal as the next statement of the class body::

        frame_skip: int = 5
        \"\"\"Physics steps per control step.\"\"\"

    Raises ``AssertionError`` when ``cls`` is not a dataclass, or when a field is not defined in
    the class's own body (inherited fields are checked on the class that defines them).
    """
    assert dataclasses.is_dataclass(cls), f"{cls.__qualname__} is not a dataclass"
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    (node,) = (n for n in tree.body if isinstance(n, ast.ClassDef))
    documented: dict[str, bool] = {}
    body = node.body
    for i, stmt in enumerate(body):
        if isinstance(stmt, ast.AnnAssign) and isinstance(stmt.target, ast.Name):
            after = body[i + 1] if i + 1 < len(body) else None
            documented[stmt.target.id] = (
                isinstance(after, ast.Expr)
                and isinstance(after.value, ast.Constant)
                and isinstance(after.value.value, str)
                and bool(after.value.value.strip())
            )
    own = {f.name for f in dataclasses.fields(cls)} & set(cls.__annotations__)
    missing_source = own - documented.keys()
    assert not missing_source, (
        f"{cls.__qualname__}: fields not found in its source: {missing_source}"
    )
    return [name for name in sorted(own) if not documented[name]]
