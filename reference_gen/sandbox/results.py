"""Result and limit types of the program sandbox (see :mod:`reference_gen.sandbox`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from reference_gen.validation.report import ProgramError


@dataclass(frozen=True)
class SandboxLimits:
    """Resource limits of one program run.

    Attributes:
        cpu_s: CPU time the program may use (compiling, loading and sampling), seconds.
            Enforced by a CPU timer that interrupts the program with a time-out error, and by
            ``RLIMIT_CPU`` (rounded up, plus 1-2 s) as a hard backstop. Default 10 s.
        wall_s: Wall-clock limit, seconds; the child is killed after it. Default 15 s.
        memory_bytes: Address space the program may add to the child's own (the interpreter
            with numpy, ~100-200 MiB, comes on top): the child's ``RLIMIT_AS`` is its size at
            start plus this. Default 1 GiB.
        max_source_bytes: Largest accepted program source, bytes (UTF-8). Default 200 000.
    """

    cpu_s: float = 10.0
    wall_s: float = 15.0
    memory_bytes: int = 1 << 30
    max_source_bytes: int = 200_000

    def __post_init__(self) -> None:
        for name in ("cpu_s", "wall_s", "memory_bytes", "max_source_bytes"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"SandboxLimits.{name} must be a positive number, got {value!r}")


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
    ``call`` (calling the function), ``child`` and ``total``, as in :class:`SandboxResult`.
    """

    value: Any
    error: ProgramError | None
    timings_ms: dict[str, float] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """``True`` when the function ran and returned a JSON-compatible value."""
        return self.error is None
