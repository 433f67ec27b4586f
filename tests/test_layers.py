"""The layers of the house keep to what they may import (docs/design.md, "Packages and what
they may import"): every import statement of a package's modules counts, deferred ones too."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _imports(folder: str) -> dict[str, set[str]]:
    """Module path -> every module its import statements name (relative ones resolved)."""
    out: dict[str, set[str]] = {}
    for path in sorted((ROOT / folder).rglob("*.py")):
        rel = path.relative_to(ROOT)
        package = ".".join(rel.parent.parts)
        names: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = package.rsplit(".", node.level - 1)[0] if node.level else ""
                module = ".".join(p for p in (base, node.module or "") if p)
                names.add(module)
                names.update(f"{module}.{a.name}" for a in node.names)
        out[rel.as_posix()] = names
    return out


def _foreign(folder: str, allowed: tuple[str, ...]) -> dict[str, list[str]]:
    """The project modules each module of ``folder`` imports outside ``allowed``."""
    bad = {}
    for path, names in _imports(folder).items():
        ours = {n for n in names if n.split(".")[0] in ("mimic_envs", "reference_gen", "mimic_cli")}
        wrong = sorted(n for n in ours if not n.startswith(allowed))
        if wrong:
            bad[path] = wrong
    return bad


@pytest.mark.parametrize(
    ("folder", "allowed"),
    [
        ("mimic_envs/ground", ("mimic_envs.ground",)),
        ("mimic_envs/robots", ("mimic_envs.robots", "mimic_envs.ground")),
        (
            "mimic_envs/references",
            ("mimic_envs.references", "mimic_envs.robots", "mimic_envs.ground"),
        ),
        ("mimic_envs", ("mimic_envs",)),
        ("reference_gen/sandbox", ("reference_gen.sandbox",)),
        (
            "reference_gen/validation",
            ("reference_gen.validation", "reference_gen.sandbox", "mimic_envs"),
        ),
        (
            "reference_gen/library",
            (
                "reference_gen.library",
                "reference_gen.validation",
                "reference_gen.text_table",
                "mimic_envs",
            ),
        ),
    ],
)
def test_layer_imports_only_what_it_may(folder, allowed):
    assert _foreign(folder, allowed) == {}


WORKER_SIDE = ("worker", "jobs", "serving", "restricted", "isolation", "policy", "framing",
               "numpy_guards", "violation_log")  # fmt: skip
"""The sandbox modules the worker (``python -I``) loads by their paths."""


def test_sandbox_worker_side_imports_the_standard_library_numpy_and_its_siblings():
    for name in WORKER_SIDE:
        tree = ast.parse((ROOT / "reference_gen/sandbox" / f"{name}.py").read_text("utf-8"))
        absolute = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                absolute.update(a.name.split(".")[0] for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                absolute.add((node.module or "").split(".")[0])
            elif isinstance(node, ast.ImportFrom):
                assert node.level == 1 and not node.module, f"{name}: siblings only"
                assert {a.name for a in node.names} <= set(WORKER_SIDE), name
        foreign = absolute - set(sys.stdlib_module_names) - {"numpy", "__future__"}
        assert not foreign, (name, sorted(foreign))
