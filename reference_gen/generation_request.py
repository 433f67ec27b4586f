"""What one generation run is asked to do, as one record.

A :class:`GenerationRequest` (what to make: prompt, robot, name, the proposer's aerial flag)
holds its :class:`GenerationOptions` (how: backend, model, mode, unit-test configuration,
repair loops, token budget, what to save). ``mimic generate`` builds one request; ``mimic
propose`` builds one set of options and :mod:`reference_gen.proposer` makes a request per
proposed skill from it; :func:`reference_gen.harness.run_generation` runs a request and its
:class:`~reference_gen.generation_result.GenerationResult` keeps it. Both check their values
when they are made, so a bad argument fails before any LLM call.

The LLM client and the progress callback are not part of the record: they are live objects,
passed to :func:`~reference_gen.harness.run_generation` beside it.
"""

from __future__ import annotations

import dataclasses
import numbers
from dataclasses import dataclass, field
from typing import Any

from mimic_envs.references.skill_names import check_skill_name
from mimic_envs.robots import normalize_name
from reference_gen.agents.llm import check_backend
from reference_gen.validation.settings import CONFIGS, DEFAULT_CONFIG

MODES: tuple[str, ...] = ("harness", "direct")
"""``harness``: planner + repair loop; ``direct``: the paper's one-call zero-shot baseline."""
DEFAULT_MAX_LOOPS = 3
"""Repair loops after the first attempt (paper: N = 3)."""
DEFAULT_TOKEN_BUDGET = 400_000
"""Tokens (input + output) one run may use; the paper's harness averages ~17K per skill."""
CLIENT_BACKEND = "custom"
"""The backend name recorded for an LLM client the caller passes in."""


@dataclass(frozen=True)
class GenerationOptions:
    """How a generation runs; one set serves every skill of a ``mimic propose`` batch.

    Raises:
        ValueError: an unknown backend, mode or configuration, a negative ``max_loops``, a
            ``token_budget`` below 1 or ``frames`` below 2.
    """

    backend: str | None = None
    """The client to build when none is passed: ``"anthropic"`` (the default; needs
    ``ANTHROPIC_API_KEY``) or ``"offline"`` (the built-in library; only its own skills). A
    client passed in is recorded as ``"custom"`` (or as one of those two names when given)."""
    model: str | None = None
    """Model id (default ``$MIMIC_MODEL`` or :data:`reference_gen.agents.llm.DEFAULT_MODEL`)."""
    mode: str = "harness"
    """``"harness"`` (planner + repair loop) or ``"direct"`` (one coder call)."""
    config: str = DEFAULT_CONFIG
    """Unit-test configuration ``"C0"`` ... ``"C7"``; C5 adds LLM-proposed skill-specific tests
    (harness mode only)."""
    max_loops: int = DEFAULT_MAX_LOOPS
    """Repair loops after the first attempt (paper: N = 3)."""
    token_budget: int | None = DEFAULT_TOKEN_BUDGET
    """Tokens (input + output) the run may use; None for no limit. When it runs out the run
    stops with ``stop_reason="token_budget: ..."``."""
    save: bool = True
    """Save a passing reference (and the transcript) to the user registry."""
    overwrite: bool = False
    """Replace an existing reference of the same (explicit) name."""
    save_failed: bool = False
    """Also save the last executable reference when nothing passed (its meta records the
    failing report)."""
    frames: int | None = None
    """Keyframes per reference (T + 1); None: one per control step of the envs, at least 150
    (:func:`~reference_gen.validation.executor.default_frames` of the program's DURATION)."""
    unsafe_no_isolation: bool = False
    """Run LLM-written code even where the sandbox's seccomp layer is unavailable
    (process-wide; not recommended)."""

    def __post_init__(self) -> None:
        if self.backend is not None and self.backend != CLIENT_BACKEND:
            check_backend(self.backend)
        if self.mode not in MODES:
            raise ValueError(f"unknown mode {self.mode!r}; choose one of {', '.join(MODES)}")
        if self.config not in CONFIGS:
            raise ValueError(
                f"unknown unit-test configuration {self.config!r}; choose one of "
                f"{', '.join(CONFIGS)}"
            )
        if not isinstance(self.max_loops, int) or self.max_loops < 0:
            raise ValueError(f"max_loops must be a non-negative integer, got {self.max_loops!r}")
        if self.token_budget is not None and not _is_int_at_least(self.token_budget, 1):
            raise ValueError(
                f"token_budget must be a positive number of tokens or None (no limit), got "
                f"{self.token_budget!r}"
            )
        if self.frames is not None and not _is_int_at_least(self.frames, 2):
            raise ValueError(
                f"frames must be an integer >= 2 (keyframes per reference) or None, got "
                f"{self.frames!r}"
            )
        for name in ("token_budget", "frames"):  # numpy integers stored as Python's (JSON)
            if getattr(self, name) is not None:
                object.__setattr__(self, name, int(getattr(self, name)))

    @property
    def max_attempts(self) -> int:
        """Programs a run may check: 1 in direct mode, else 1 + ``max_loops``."""
        return 1 if self.mode == "direct" else 1 + self.max_loops

    def to_dict(self) -> dict[str, Any]:
        """The options as JSON-ready values."""
        return dataclasses.asdict(self)


def _is_int_at_least(value: object, minimum: int) -> bool:
    """An integer (numpy's too), not a bool, of at least ``minimum``."""
    return isinstance(value, numbers.Integral) and not isinstance(value, bool) and value >= minimum


@dataclass(frozen=True)
class GenerationRequest:
    """One generation run: the skill to make and the :class:`GenerationOptions` to make it with.

    The prompt is stored stripped and the robot under its registry name (``"Go2W"`` ->
    ``"go2w"``).

    Raises:
        ValueError: an empty prompt, an unknown robot, or a ``name`` that is not CamelCase.
    """

    prompt: str
    """The skill in natural language."""
    robot: str
    """``"go2"`` or ``"go2w"``."""
    name: str | None = None
    """CamelCase skill name; when None, derived from the planner's ``NAME:`` line (or the
    prompt), with a numeric suffix if that name is taken."""
    aerial: bool | None = None
    """The skill proposer's flag (True: the skill has flight phases). The plan's own
    ``AERIAL:`` line or contact phases take precedence; without a plan or flag the program's
    ``AERIAL`` counts. A program that disagrees is overridden and told why."""
    options: GenerationOptions = field(default_factory=GenerationOptions)
    """How to run it."""

    def __post_init__(self) -> None:
        if not isinstance(self.prompt, str) or not self.prompt.strip():
            raise ValueError("the skill prompt is empty; describe the skill in a sentence")
        object.__setattr__(self, "prompt", self.prompt.strip())
        object.__setattr__(self, "robot", normalize_name(self.robot))
        if self.name is not None:
            check_skill_name(self.name)

    @property
    def named(self) -> bool:
        """The caller chose the skill name (it is never changed to a free one)."""
        return self.name is not None

    def to_dict(self) -> dict[str, Any]:
        """The request as JSON-ready values (the transcript records it)."""
        return {
            "prompt": self.prompt,
            "robot": self.robot,
            "name": self.name,
            "aerial": self.aerial,
            "options": self.options.to_dict(),
        }
