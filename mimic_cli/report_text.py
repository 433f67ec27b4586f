"""A unit-test report as people read it: each test's verdict, what it found, its score.

Scores are on each test's own scale (``joint_limits`` scores 0 when no joint leaves its
range, ``base_height`` +1 on a pass), so a bare ``+0.000`` beside a pass reads like a zero
mark; each score is printed with what a pass scores. The checks beyond the paper that the
configuration reports but does not gate on are printed when they fail or warn, as ``[info]``
lines naming the configuration that gates them.
"""

from __future__ import annotations

from typing import Any

PASS_SCORE = {
    "base_height": "+1 on a pass",
    "joint_limits": "0 = no joint out of range, -1 per joint out",
    "feet_air_time": "+1 on a pass",
    "ground_penetration": "+1 on a pass, down to -1",
}
"""What each built-in unit test scores (see ``reference_gen.validation.unit_tests``)."""


def format_unit_tests(report: Any) -> str:
    """Multi-line text of a unit-test report (a ``UnitTestReport`` or its ``to_dict()``)."""
    if hasattr(report, "to_dict"):
        report = report.to_dict()
    error = report.get("error")
    if error:
        # the program's message, indented: none of its lines can pass for a report line
        message = str(error.get("message")).replace("\n", "\n    ")
        return f"FAILED to execute: {error.get('kind')}: {message}"
    tests = report.get("tests") or {}

    def skipped(t: dict) -> bool:  # passed without being checked (e.g. air time of a flip)
        return bool(t.get("passed")) and str(t.get("message", "")).startswith("skipped")

    n_skipped = sum(skipped(t) for t in tests.values())
    passed = sum(bool(t.get("passed")) for t in tests.values()) - n_skipped
    verdict = "PASSED" if report.get("passed") else "FAILED"
    checked = f"{passed} of {len(tests) - n_skipped} unit tests pass"
    if n_skipped:
        checked += f", {n_skipped} skipped"
    lines = [
        f"{verdict}: {checked} (configuration "
        f"{report.get('config')}, total score {float(report.get('score', 0.0)):+.2f})"
    ]
    for name, t in tests.items():
        scale = PASS_SCORE.get(name)
        score = f"score {float(t.get('value', 0.0)):+g}" + (f"; {scale}" if scale else "")
        mark = "skip" if skipped(t) else "pass" if t.get("passed") else "FAIL"
        lines.append(f"  [{mark}] {name}: {t.get('message', '')} ({score})")
    lines += failing_figures(report)
    return "\n".join(lines)


def failing_figures(report: dict[str, Any]) -> list[str]:
    """``[info]`` lines for the reported checks this configuration does not gate on (slip,
    joint speed, dynamics) that fail or pass with a warning: a PASSED verdict must not hide
    them."""
    failing = {
        k: t
        for k, t in (report.get("figures") or {}).items()
        if not t.get("passed") or (t.get("details") or {}).get("warning")
    }
    if not failing:
        return []
    from reference_gen.validation.settings import CONFIGS

    config = report.get("config")
    lines = []
    for name, t in failing.items():
        gate = next((c for c, tests in CONFIGS.items() if name in tests), None)
        where = f"; --config {gate} gates it" if gate else ""
        lines.append(f"  [info] {name}: {t.get('message', '')} (not gating under {config}{where})")
    return lines
