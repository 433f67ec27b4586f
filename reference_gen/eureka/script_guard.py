"""Whether the running script keeps its code under ``if __name__ == "__main__":``.

A process started with ``spawn`` (each Eureka candidate trains in one) imports the calling
script again, so the script's top-level code outside that guard runs once more in every child:
a search started there would start another search per candidate. :func:`unguarded_main_line`
finds such a call, so that it can be refused before any child starts.
"""

from __future__ import annotations

import ast
import sys

__all__ = ["unguarded_main_line"]


def unguarded_main_line() -> int | None:
    """The line of the running script (``__main__``) whose top level is executing now, when it
    is outside an ``if __name__ == "__main__":`` block; None when it is inside one, or there is
    no script file (an interactive session, ``python -c``).

    A ``spawn`` child imports the script again, so top-level code outside the guard runs once
    more in every candidate's process (a second search per candidate).
    """
    main = sys.modules.get("__main__")
    path = getattr(main, "__file__", None)
    if main is None or not path:
        return None
    frame, line = sys._getframe(1), None
    while frame is not None:  # the outermost frame running the script's top level
        if frame.f_code.co_name == "<module>" and frame.f_globals is vars(main):
            line = frame.f_lineno
        frame = frame.f_back
    if line is None:
        return None
    try:
        with open(path, encoding="utf-8") as f:
            tree = ast.parse(f.read())
    except (OSError, UnicodeDecodeError, SyntaxError, ValueError):
        return None
    guarded = any(
        isinstance(node, ast.If)
        and _is_main_test(node.test)
        and node.lineno <= line <= (node.end_lineno or node.lineno)
        for node in ast.walk(tree)
    )
    return None if guarded else line


def _is_main_test(test: ast.expr) -> bool:
    """``__name__ == "__main__"`` (either way round)."""
    if not (isinstance(test, ast.Compare) and len(test.ops) == 1):
        return False
    if not isinstance(test.ops[0], ast.Eq):
        return False
    sides = [test.left, test.comparators[0]]
    names = [s.id for s in sides if isinstance(s, ast.Name)]
    values = [s.value for s in sides if isinstance(s, ast.Constant)]
    return names == ["__name__"] and values == ["__main__"]
