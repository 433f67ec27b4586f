"""The skill taxonomy of the skill proposer: motion regimes and the six categories.

Paper, "Automatic Skill Generation": the proposer's 65 Go2-W skills span "six taxonomy
categories" across the Active (wheel-driven), Passive (limb-driven) and Hybrid motion regimes,
and the proposer is told to vary "contact patterns, base motion (translation, rotation, or
vertical motion), limb coordination, and stylistic or agility characteristics". The paper
does not name the six categories. **Our reading** takes those six diversity axes as the
categories: contact patterns, base translation, base rotation, vertical motion, limb
coordination, style / agility. Every proposal carries one regime (:data:`REGIMES`) and one
category (:data:`CATEGORIES`, the axis that defines the skill); :func:`taxonomy_counts` and
:func:`format_taxonomy` give the per-regime and per-category counts that the paper's figure
shows.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable

from reference_gen.text_table import text_table

ACTIVE = "Active wheel-driven"
PASSIVE = "Passive limb-driven"
HYBRID = "Hybrid"

REGIMES: dict[str, tuple[str, ...]] = {
    "go2w": (ACTIVE, PASSIVE, HYBRID),
    "go2": (PASSIVE,),
}
"""Motion regimes per robot (the proposal's ``tag``); the Go2 has no wheels."""

CATEGORIES: dict[str, str] = {
    "Contact patterns": "which feet or wheels touch the ground, and when (gaits, stances on "
    "two legs or wheels, handstands, wheelies)",
    "Base translation": "where the trunk travels: forward, backward, sideways, diagonally, "
    "along curves",
    "Base rotation": "how the trunk turns: yaw spins and pulses, pitch and roll tilts, "
    "rotations in place",
    "Vertical motion": "how the trunk moves up and down: hops, jumps, crouches, bobbing, "
    "rising and lowering",
    "Limb coordination": "which legs move together: diagonal pairs, front / rear pairs, "
    "left / right pairs, single legs, all four",
    "Style / agility": "how the motion is performed: slow and controlled, rhythmic, "
    "explosive, acrobatic (flips, balance tricks)",
}
"""The six categories (our reading of the paper's diversity axes) and what each covers."""

_CATEGORY_KEYS: tuple[tuple[str, str], ...] = (
    ("contact", "Contact patterns"),
    ("gait", "Contact patterns"),
    ("translation", "Base translation"),
    ("travel", "Base translation"),
    ("locomotion", "Base translation"),
    ("rotation", "Base rotation"),
    ("rotat", "Base rotation"),
    ("vertical", "Vertical motion"),
    ("coordination", "Limb coordination"),
    ("limb", "Limb coordination"),
    ("style", "Style / agility"),
    ("agil", "Style / agility"),
    ("acrobat", "Style / agility"),
)

BUILTIN_CATEGORIES: dict[tuple[str, str], str] = {
    ("go2", "Trot"): "Contact patterns",
    ("go2", "Bound"): "Vertical motion",
    ("go2w", "Trot"): "Limb coordination",
    ("go2w", "FrontFlip"): "Style / agility",
    ("go2w", "SideFlip"): "Style / agility",
    ("go2w", "AerialCrossover"): "Limb coordination",
    ("go2w", "ReverberatingYawPulse"): "Base rotation",
    ("go2w", "CrabDiagonalScuttle"): "Base translation",
    ("go2w", "HandstandWalk"): "Contact patterns",
    ("go2w", "HandstandSkate"): "Style / agility",
    ("go2w", "WheelieRoll"): "Contact patterns",
    ("go2w", "SpinTransition"): "Base rotation",
}
"""The category of each built-in skill (what the offline backend's proposer reports)."""

UNCATEGORISED = "(none)"
"""Counting label of a proposal without a usable category."""


def regimes_for(robot: str) -> tuple[str, ...]:
    """The regimes a robot's skills can have (Go2-W's three for an unknown robot)."""
    return REGIMES.get(robot, REGIMES["go2w"])


def match_regime(tag: str, robot: str) -> str:
    """Map a free-form regime tag onto the robot's regimes (the first one when nothing fits)."""
    regimes = regimes_for(robot)
    low = tag.strip().lower()
    for regime in regimes:
        if low == regime.lower():
            return regime
    for key, regime in (
        ("hybrid", HYBRID),
        ("wheel", ACTIVE),
        ("active", ACTIVE),
        ("limb", PASSIVE),
        ("passive", PASSIVE),
    ):
        if key in low and regime in regimes:
            return regime
    return regimes[0]


def match_category(text: str) -> str | None:
    """Map a free-form category onto :data:`CATEGORIES`; None when nothing fits."""
    low = text.strip().lower()
    if not low:
        return None
    for category in CATEGORIES:
        if low == category.lower() or low == category.lower().replace(" / ", "/"):
            return category
    for key, category in _CATEGORY_KEYS:
        if key in low:
            return category
    return None


def taxonomy_counts(
    pairs: Iterable[tuple[str, str | None]], robot: str
) -> dict[str, dict[str, int]]:
    """Counts of (regime, category) pairs: ``{"regimes", "categories", "cells"}``.

    ``regimes`` and ``categories`` list every regime of the robot and all six categories (zeros
    included, in the fixed order); a pair without a category counts under
    :data:`UNCATEGORISED`. ``cells`` maps ``"<regime> / <category>"`` to its count (non-zero
    cells only).
    """
    items = [(regime, category or UNCATEGORISED) for regime, category in pairs]
    regimes = {r: 0 for r in regimes_for(robot)}
    categories = {c: 0 for c in CATEGORIES}
    for regime, category in items:
        regimes[regime] = regimes.get(regime, 0) + 1
        categories[category] = categories.get(category, 0) + 1
    cells = Counter(f"{r} / {c}" for r, c in items)
    return {"regimes": regimes, "categories": categories, "cells": dict(cells)}


def format_taxonomy(pairs: Iterable[tuple[str, str | None]], robot: str) -> str:
    """A category x regime table of counts with totals (the paper's taxonomy figure as text)."""
    items = [(regime, category or UNCATEGORISED) for regime, category in pairs]
    counts = taxonomy_counts(items, robot)
    regimes = list(counts["regimes"])
    cells = Counter(items)
    header = ["category", *regimes, "total"]
    rows = [header]
    for category, total in counts["categories"].items():
        rows.append([category, *(str(cells[(r, category)]) for r in regimes), str(total)])
    rows.append(["total", *(str(counts["regimes"][r]) for r in regimes), str(len(items))])
    return text_table(rows)
