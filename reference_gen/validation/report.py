"""What validating a program gives back: :class:`TestResult` per unit test and the
:class:`UnitTestReport` of a program, shared by the executor, the unit tests and the harness.

A program that fails before it can be tested carries the sandbox's or the executor's
:class:`~reference_gen.sandbox.results.ProgramError` (``report.error``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from reference_gen.sandbox.results import ProgramError

if TYPE_CHECKING:
    from mimic_envs.references import Reference


def frame_list(idx: np.ndarray, limit: int = 6) -> str:
    """Human list of frame indices for messages: runs collapsed, at most ``limit`` runs."""
    idx = np.asarray(idx, dtype=int)
    if idx.size == 0:
        return "none"
    runs: list[tuple[int, int]] = []
    start = prev = int(idx[0])
    for i in idx[1:]:
        i = int(i)
        if i != prev + 1:
            runs.append((start, prev))
            start = i
        prev = i
    runs.append((start, prev))
    text = ", ".join(f"{a}" if a == b else f"{a}-{b}" for a, b in runs[:limit])
    if len(runs) > limit:
        text += f", ... ({idx.size} frames in all)"
    return text


@dataclass(frozen=True)
class TestResult:
    """One unit test's outcome: its scalar reward, verdict and a one-line reason."""

    __test__: ClassVar[bool] = False  # not a pytest test class, though its name says Test

    value: float
    passed: bool
    message: str
    details: dict[str, Any] | None = None
    """Named figures behind the verdict (peaks, means, joints), for reports and benchmarks."""

    def to_dict(self) -> dict[str, Any]:
        out = {"value": float(self.value), "passed": bool(self.passed), "message": self.message}
        if self.details is not None:
            out["details"] = self.details
        return out


@dataclass
class UnitTestReport:
    """Verdict of a trajectory program or reference under one unit-test configuration.

    ``to_dict()`` is the JSON contract of docs/design.md: ``{"passed", "score", "config", "tests":
    {name: {"value", "passed", "message"}}, "error"}``, plus ``"figures"``: the checks beyond
    the paper (slip, joint speed, dynamic plausibility) that this configuration computes and
    reports but does not gate on (they gate under C6 / C7, where they sit in ``tests``).
    """

    passed: bool
    score: float
    config: str
    tests: dict[str, TestResult] = field(default_factory=dict)
    error: ProgramError | None = None
    reference: Reference | None = field(default=None, repr=False)
    timings_ms: dict[str, float] = field(default_factory=dict)
    """Wall time of each stage (sandbox, sampling, ik, fk, unit_tests, total), ms."""
    isolation: list[str] | None = None
    """The sandbox's OS isolation layers the program ran under (``check_program`` sets it;
    not part of :meth:`to_dict`, which a reference's meta stores: ``mimic check --json``
    adds it)."""
    figures: dict[str, TestResult] = field(default_factory=dict)
    """Reported, non-gating checks of this configuration (see the class docstring)."""

    def to_dict(self) -> dict[str, Any]:
        return {
            "passed": bool(self.passed),
            "score": float(self.score),
            "config": self.config,
            "tests": {k: v.to_dict() for k, v in self.tests.items()},
            "error": None if self.error is None else self.error.to_dict(),
            "figures": {k: v.to_dict() for k, v in self.figures.items()},
        }

    def summary(self, figures: bool = True) -> str:
        """Multi-line text for people and the diagnosis agent.

        Args:
            figures: include the reported, non-gating checks (``[info]`` lines). The agents
                get the summary without them, so the configuration alone decides what they
                are asked to fix.
        """
        if self.error is not None:
            return f"FAILED to execute: {self.error}"
        head = f"{'PASSED' if self.passed else 'FAILED'} ({self.config}, score {self.score:+.2f})"
        lines = [head]
        for name, t in self.tests.items():
            lines.append(
                f"  [{'pass' if t.passed else 'FAIL'}] {name} = {t.value:+.3f}: {t.message}"
            )
        if figures:
            for name, t in self.figures.items():
                mark = "ok" if t.passed else "over"
                lines.append(f"  [info, {mark}] {name} = {t.value:+.3f}: {t.message}")
        return "\n".join(lines)
