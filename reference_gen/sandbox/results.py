"""What the sandbox gives back: :class:`ProgramError`, :class:`SandboxResult`,
:class:`FunctionResult` and the sampled :class:`ProgramOutput`.

Everything that can go wrong with a trajectory program comes back as a :class:`ProgramError`
value (never as an exception escaping to the caller), so the repair loop can hand it to the
diagnosis agent as text.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np


def printable(text: str) -> str:
    """``text`` with every control character but newline and tab escaped (``\\x1b``): a
    program's own message then cannot move the cursor, clear the screen or colour the
    terminal it is printed to."""
    return "".join(c if c in "\n\t" or c.isprintable() else repr(c)[1:-1] for c in text)


@dataclass(frozen=True)
class ProgramError:
    """A structured failure of a trajectory program, readable by a person and by an LLM."""

    kind: str
    """One of :data:`~reference_gen.sandbox.policy.ERROR_KINDS`."""
    message: str
    """One or more lines saying what went wrong and, where possible, how to fix it."""
    line: int | None = None
    """Line in the program source the error points at, when known."""
    function: str | None = None
    """The program function involved (``"foot_positions"`` ...), when known."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "message", printable(str(self.message)))

    def to_dict(self) -> dict[str, Any]:
        """JSON form: ``{"kind", "message", "line", "function"}``."""
        return asdict(self)

    def __str__(self) -> str:
        where = f" (line {self.line})" if self.line else ""
        return f"{self.kind}{where}: {self.message}"


@dataclass(frozen=True)
class ProgramOutput:
    """A trajectory program sampled at ``N`` phases (all arrays float64, all values finite).

    Attributes:
        phases: ``(N,)`` the phases the program was sampled at.
        base_position: ``(N, 3)`` world-frame base position, m.
        base_orientation: ``(N, 3)`` roll, pitch, yaw, rad.
        foot_positions: ``(N, 4, 3)`` feet FL, FR, RL, RR in the base frame, m, or ``None``.
        joint_positions: ``(N, 12)`` joint angles, rad, or ``None``. At least one of the two is
            set; when the program defines both, both are returned.
        wheel_velocities: ``(N, 4)`` rad/s, or ``None`` (not defined, or ``wheels=False``).
        duration: ``DURATION``, seconds, in (0, 60].
        cyclic: ``CYCLIC``.
        aerial: ``AERIAL``.
    """

    phases: np.ndarray
    base_position: np.ndarray
    base_orientation: np.ndarray
    foot_positions: np.ndarray | None
    joint_positions: np.ndarray | None
    wheel_velocities: np.ndarray | None
    duration: float
    cyclic: bool
    aerial: bool


@dataclass
class SandboxResult:
    """Outcome of one program run: ``output`` on success, else ``error``.

    ``timings_ms`` holds wall times in milliseconds: ``startup`` (starting the worker, 0 when
    warm), ``exec`` (loading the program, in the child), ``sampling`` (calling its functions,
    in the child), ``child`` (fork to reap) and ``total`` (the whole call); the in-child ones
    are missing when the run failed early.
    """

    output: ProgramOutput | None
    error: ProgramError | None
    timings_ms: dict[str, float] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """``True`` when the program ran and every output passed the checks."""
        return self.error is None and self.output is not None


@dataclass
class FunctionResult:
    """Outcome of one :meth:`Sandbox.run_function` call: ``value`` on success, else ``error``.

    ``value`` is plain JSON data (``None``, bools, ints, finite floats, strings, lists and
    dicts with string keys). ``timings_ms`` holds ``startup``, ``exec`` (loading the program),
    ``top_level`` (the CPU time of its top level), ``call`` (calling the function), ``child``
    and ``total``, as in :class:`SandboxResult`.
    """

    value: Any
    error: ProgramError | None
    timings_ms: dict[str, float] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """``True`` when the function ran and returned a JSON-compatible value."""
        return self.error is None
