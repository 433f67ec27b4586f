"""Whether a skill is aerial: decided by the plan or the proposer, checked against the program.

A program's ``AERIAL`` constant switches the feet air-time test off, so a program must not be
the one to decide it. In the harness the decision comes from the motion plan (its ``AERIAL:``
line, else its sub-phase table: a row with all four legs in the air) or, when the plan says
neither, from the skill proposer's flag; only without both does the program's own constant
count. :func:`decide_aerial` makes that choice, :func:`declared_aerial` reads the program's
constant without running it, and :func:`aerial_note` is the sentence the diagnosis agent gets
when the two disagree.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from typing import Any

from reference_gen.sandbox import python_source


@dataclass(frozen=True)
class AerialDecision:
    """Whether the skill is checked as aerial, where that came from, and the program's view."""

    value: bool | None
    """The override passed to the executor (None: the program's ``AERIAL`` is used)."""
    source: str
    """``"plan"``, ``"proposer"`` or ``"program"``."""
    declared: bool | None = None
    """The program's own ``AERIAL`` (None when it is not a literal True / False)."""

    @property
    def disagrees(self) -> bool:
        """The program declares the opposite of what the plan or proposer decided."""
        return self.value is not None and self.declared is not None and self.declared != self.value

    def to_dict(self) -> dict[str, Any]:
        return {"used": self.value, "source": self.source, "program": self.declared}


def declared_aerial(source: str | None) -> bool | None:
    """The literal value of the program's module-level ``AERIAL`` (parsed, never executed)."""
    if not source:
        return None
    try:
        tree = python_source.parse(source)
    except (SyntaxError, ValueError):
        return None
    value: bool | None = None
    for node in tree.body:
        targets = []
        if isinstance(node, ast.Assign):
            targets, expr = node.targets, node.value
        elif isinstance(node, ast.AnnAssign) and node.value is not None:
            targets, expr = [node.target], node.value
        if any(isinstance(t, ast.Name) and t.id == "AERIAL" for t in targets):
            value = (
                expr.value
                if isinstance(expr, ast.Constant) and isinstance(expr.value, bool)
                else None
            )
    return value


def decide_aerial(
    plan_aerial: bool | None, proposer_aerial: bool | None, program: str | None
) -> AerialDecision:
    """The plan's aerial flag, else the proposer's, else None (the program's ``AERIAL``)."""
    declared = declared_aerial(program)
    if plan_aerial is not None:
        return AerialDecision(plan_aerial, "plan", declared)
    if proposer_aerial is not None:
        return AerialDecision(proposer_aerial, "proposer", declared)
    return AerialDecision(None, "program", declared)


def aerial_note(decision: AerialDecision, air_time_active: bool) -> str:
    """What the diagnosis agent is told when the program's ``AERIAL`` disagrees ("" if not)."""
    if not decision.disagrees:
        return ""
    who = "the motion plan" if decision.source == "plan" else "the skill proposer"
    if decision.value:
        what = f"{who} has flight phases, so the reference was checked as aerial (AERIAL = True)"
        test = (
            "; the feet_air_time test was skipped as for an aerial skill" if air_time_active else ""
        )
        fix = "Set AERIAL = True to match."
    else:
        what = (
            f"{who} has no flight phase (no sub-phase with all four legs in the air), so the "
            "reference was checked as a non-aerial skill (AERIAL = False)"
        )
        test = "; the feet_air_time test was run, not skipped" if air_time_active else ""
        fix = (
            "Follow the plan: set AERIAL = False and keep a foot on the ground, or, if the skill "
            "really needs flight, revise the plan's contact phases."
        )
    return (
        f"AERIAL mismatch: the program sets AERIAL = {decision.declared}, but {what}{test}. {fix}"
    )
