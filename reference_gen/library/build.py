"""The library build: compile the built-in skill programs into the shipped reference files.

:func:`compile_library` runs every program through :func:`reference_gen.check_program` and
writes the references that pass to ``<out_dir>/<robot>/<Skill>.npz``; the shipped files in
:data:`mimic_envs.references.BUILTIN_DIR` are made this way.

Compiling is reproducible: the programs are deterministic, the ``created`` stamp is the fixed
:data:`BUILTIN_CREATED`, and a file whose content would not change is left untouched, so
recompiling gives byte-identical files.

Command line::

    python -m reference_gen.library                 # compile all, write the shipped files
    python -m reference_gen.library --skill FrontFlip --out /tmp/refs
    python -m reference_gen.library --check         # verify the shipped files are up to date
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mimic_envs.references import BUILTIN_DIR, Reference, write_npz_atomic
from mimic_envs.robots import ROBOT_NAMES, normalize_name
from reference_gen.library.catalogue import LIBRARY, SkillRecord, load_program
from reference_gen.validation.check import check_program
from reference_gen.validation.report import UnitTestReport

GENERATOR = "mimicagent builtin library"
"""``meta["generator"]`` of every built-in reference."""
BUILTIN_CREATED = "2025-01-01T00:00:00+00:00"
"""Fixed ``meta["created"]`` of the built-in references (keeps recompiling reproducible)."""
FRAMES: int | None = None
"""Keyframes per built-in reference (T + 1); None: the executor's default, one per env
control step and at least 150 (:func:`reference_gen.validation.executor.default_frames`)."""


@dataclass
class CompileResult:
    """Outcome of compiling one built-in skill."""

    record: SkillRecord
    report: UnitTestReport
    """The :class:`~reference_gen.validation.report.UnitTestReport` of the program."""
    path: Path
    status: str
    """``"written"``, ``"unchanged"`` (the file already had this content), ``"failed"`` (did
    not pass: nothing written), ``"ok"`` / ``"stale"`` / ``"missing"`` (``check`` mode)."""

    @property
    def passed(self) -> bool:
        return bool(self.report.passed)

    @property
    def reference(self) -> Reference | None:
        return self.report.reference


def build_reference(record: SkillRecord, frames: int | None = FRAMES) -> UnitTestReport:
    """Check a built-in program and build its reference with the library's meta.

    Returns:
        The :class:`~reference_gen.validation.report.UnitTestReport`; ``.reference`` is set when the
        program executed.
    """
    meta = {
        "prompt": record.prompt,
        "generator": GENERATOR,
        "created": BUILTIN_CREATED,
        "description": record.description,
        "tag": record.tag,
        "tokens": {"input": 0, "output": 0, "total": 0, "calls": 0},
    }
    return check_program(
        load_program(record.robot, record.skill),
        record.robot,
        frames=frames,
        skill=record.skill,
        meta=meta,
    )


def reference_differences(
    reference: Reference, path: str | Path, *, atol: float = 0.0
) -> list[str]:
    """Fields of the file at ``path`` that differ from ``reference`` (empty: same content).

    Arrays are compared with absolute tolerance ``atol`` (0: exactly); ``meta`` as its JSON
    text when ``atol`` is 0, else as parsed JSON whose numbers may differ by ``atol`` plus a
    relative ``atol`` (the unit-test figures it records are sums whose last digits move with
    the numpy / MuJoCo build). A missing or unreadable file differs in ``"<file>"``.
    """
    new = reference.to_npz_dict()
    try:
        with np.load(Path(path), allow_pickle=False) as old:
            if set(old.files) != set(new):
                return ["<keys>"]
            diffs = []
            for key, value in new.items():
                a = old[key]
                if a.shape != value.shape:
                    diffs.append(key)
                elif key == "meta" and atol > 0:
                    if not _json_close(json.loads(str(a)), json.loads(str(value)), atol):
                        diffs.append(key)
                elif key == "meta" or value.dtype == bool:
                    if not np.array_equal(a, value):
                        diffs.append(key)
                elif not np.allclose(a, value, rtol=0.0, atol=atol):
                    diffs.append(key)
            return diffs
    except (OSError, ValueError):
        return ["<file>"]


def _json_close(a: Any, b: Any, atol: float) -> bool:
    """Whether two parsed JSON values are equal, numbers to ``atol`` absolute plus relative."""
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b
    if isinstance(a, int | float) and isinstance(b, int | float):
        return math.isclose(a, b, rel_tol=atol, abs_tol=atol)
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_json_close(a[k], b[k], atol) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_json_close(x, y, atol) for x, y in zip(a, b, strict=True))
    return a == b


def _selected(skills: Iterable[str] | None, robots: Iterable[str] | None) -> list[SkillRecord]:
    chosen = list(LIBRARY)
    if robots is not None:
        names = {normalize_name(r) for r in robots}
        chosen = [r for r in chosen if r.robot in names]
    if skills is not None:
        wanted = list(skills)
        known = {r.skill for r in chosen}
        unknown = [s for s in wanted if s not in known]
        if unknown:
            raise KeyError(
                f"unknown built-in skill(s) {', '.join(unknown)}; built-in: "
                f"{', '.join(sorted(known))}"
            )
        chosen = [r for r in chosen if r.skill in wanted]
    return chosen


def compile_library(
    out_dir: str | Path = BUILTIN_DIR,
    skills: Iterable[str] | None = None,
    *,
    robots: Iterable[str] | None = None,
    check: bool = False,
    frames: int | None = FRAMES,
) -> list[CompileResult]:
    """Build every (selected) built-in reference and write those that pass the unit tests.

    Each program is run through :func:`reference_gen.check_program` (C4, ``frames``
    keyframes). A failing program is reported and NOT written (an existing file is left as it
    is). A passing one is written atomically to ``<out_dir>/<robot>/<Skill>.npz`` unless the
    file already holds exactly this content.

    Args:
        out_dir: registry root to write into (default: the package's built-in folder).
        skills: skill names to compile (all when None); a name present for both robots (Trot)
            compiles both unless ``robots`` narrows it.
        robots: robot names to compile (all when None).
        check: write nothing; compare the files in ``out_dir`` with a fresh build instead
            (status ``"ok"``, ``"stale"`` or ``"missing"``).
        frames: keyframes per reference (None: :data:`FRAMES`' default).

    Raises:
        KeyError: an unknown skill name.
    """
    out = Path(out_dir)
    results = []
    for record in _selected(skills, robots):
        report = build_reference(record, frames)
        path = out / record.robot / f"{record.skill}.npz"
        ref = report.reference
        if not report.passed or ref is None:
            status = "failed"
        elif check:
            if not path.is_file():
                status = "missing"
            else:
                status = "stale" if reference_differences(ref, path, atol=1e-9) else "ok"
        elif path.is_file() and not reference_differences(ref, path):
            status = "unchanged"
        else:
            write_npz_atomic(ref, path, overwrite=True)
            # Package data must be readable by everyone (the atomic writer's temporary file
            # is created owner-only).
            path.chmod(0o644)
            status = "written"
        results.append(CompileResult(record, report, path, status))
    return results


def _extra_verdict(result: CompileResult) -> str:
    """The checks beyond the paper (slip, joint speed, dynamics), reported for every build."""
    failed = [name for name, t in result.report.figures.items() if not t.passed]
    if not result.report.figures:
        return "-"
    return "pass" if not failed else "fail: " + ", ".join(failed)


def format_table(results: Sequence[CompileResult]) -> str:
    """A text table of compile results: skill, passed (C4), score, frames, duration, the C7-only
    checks (reported, not gating the build), status."""
    head = f"{'robot':<6} {'skill':<22} {'passed':<7} {'score':>6} {'frames':>6} {'duration':>9}"
    head += "  C7-only checks"
    lines = [head + "  status", "-" * (len(head) + 10)]
    for r in results:
        ref = r.reference
        frames = str(ref.num_frames) if ref is not None else "-"
        duration = f"{ref.duration_s:.3f} s" if ref is not None else "-"
        lines.append(
            f"{r.record.robot:<6} {r.record.skill:<22} {'yes' if r.passed else 'NO':<7} "
            f"{r.report.score:>+6.2f} {frames:>6} {duration:>9}  {_extra_verdict(r):<15}  "
            f"{r.status}"
        )
        if not r.passed:
            lines.append("    " + r.report.summary().replace("\n", "\n    "))
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m reference_gen.library``: compile the built-in references, print a table.

    Exit status 0 when every selected skill passed (and, with --check, every file is up to
    date), 1 otherwise.
    """
    parser = argparse.ArgumentParser(
        prog="python -m reference_gen.library",
        description="Compile the built-in skill library into reference files.",
    )
    parser.add_argument(
        "--skill", action="append", help="compile only this skill (repeatable; default: all)"
    )
    parser.add_argument(
        "--robot", action="append", choices=ROBOT_NAMES, help="compile only this robot's skills"
    )
    parser.add_argument(
        "--out", type=Path, default=BUILTIN_DIR, help=f"registry root (default: {BUILTIN_DIR})"
    )
    parser.add_argument(
        "--check",
        action="store_true",
        help="write nothing; verify the files in --out match a fresh compile",
    )
    args = parser.parse_args(argv)
    try:
        results = compile_library(args.out, args.skill, robots=args.robot, check=args.check)
    except KeyError as exc:
        print(f"error: {exc.args[0]}", file=sys.stderr)
        return 2
    print(format_table(results))
    bad = [r for r in results if r.status in ("failed", "stale", "missing")]
    if bad:
        print(f"{len(bad)} of {len(results)} skill(s) need attention", file=sys.stderr)
        return 1
    return 0
