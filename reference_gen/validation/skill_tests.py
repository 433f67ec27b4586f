"""C5: skill-specific unit tests written by the unit-test proposer, run sandboxed.

The unit_test_proposer agent (paper, "Unit Test Ablation", configuration C5) writes a small
program defining one to a few functions ``check_<name>(ref) -> (value, passed, message)``
over a read-only dict of reference arrays (:func:`reference_view` documents the keys). This
module turns such a program into ``extra_tests`` for
:func:`reference_gen.check_program` / :func:`reference_gen.run_unit_tests`.

The program is LLM-written, so it is never executed in the caller's process: every
``check_*`` function is called through :func:`reference_gen.sandbox.run_function`, i.e. in the
same warm, forked, resource-limited sandbox as trajectory programs, with the same static check,
restricted builtins, math/numpy-only imports, numpy proxy without file IO, wall-clock kill and
OS isolation (seccomp allow-list, unprivileged uid, namespaces:
:mod:`reference_gen.sandbox.isolation`).
The reference arrays go to the child as raw bytes (read-only there) and each result comes back
as JSON, re-checked here.

A skill test that cannot be evaluated (it raises, times out, or returns something other than
``(value, passed, message)``) is reported as *skipped*: value 0, passed, with the reason in
its message, so a broken LLM-written test never blocks an otherwise valid trajectory.
"""

from __future__ import annotations

import ast
import json
import math
import threading
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from mimic_envs.ground import rotations
from mimic_envs.robots import load as load_robot
from reference_gen.sandbox import SandboxLimits, python_source, run_function, static_check
from reference_gen.validation.report import TestResult
from reference_gen.validation.unit_tests import end_effector_clearance

if TYPE_CHECKING:
    from mimic_envs.references import Reference
    from mimic_envs.robots import RobotSpec
    from reference_gen.validation.unit_tests import ExtraTest

CHECK_PREFIX = "check_"
"""Functions of a skill-test program that are tests."""
REPORT_PREFIX = "skill_"
"""Prefix of the skill tests' names in unit-test reports (``check_flip`` -> ``skill_flip``)."""
MAX_TESTS = 5
"""Most skill tests used from one program (the first ones, in source order)."""

VIEW_KEYS: tuple[str, ...] = (
    "base_pos",
    "base_quat",
    "base_euler",
    "base_rot_accum",
    "base_lin_vel",
    "base_ang_vel",
    "joint_pos",
    "foot_pos",
    "foot_height",
    "contacts",
    "wheel_vel",
    "phase",
    "dt",
    "duration_s",
    "standing_height",
)
"""Keys of the dict a skill test receives (see :func:`reference_view`)."""


@dataclass(frozen=True)
class SkillTestLimits:
    """Resource limits of one evaluation of a skill-test program."""

    cpu_s: float = 5.0
    """CPU seconds for loading the program and running one of its checks."""
    wall_s: float = 20.0
    """Wall-clock limit of each check, s; the child is killed after it."""
    memory_bytes: int = 512 << 20
    """Address space the checks may add on top of the interpreter with numpy."""


@dataclass(frozen=True)
class SkillTestRun:
    """Outcome of one sandboxed evaluation: per-test results, or the error that stopped it."""

    results: dict[str, dict[str, Any]] = field(default_factory=dict)
    """``check_<name>`` -> ``{"value", "passed", "message"}`` or ``{"error": str}``."""
    error: str | None = None


# --------------------------------------------------------------------------- parent side


def test_function_names(source: str) -> list[str]:
    """Top-level ``check_*`` functions of a program, in source order (no execution)."""
    tree = python_source.parse(source)
    return [
        node.name
        for node in tree.body
        if isinstance(node, ast.FunctionDef) and node.name.startswith(CHECK_PREFIX)
    ]


def reference_view(reference: Reference, spec: RobotSpec | None = None) -> dict[str, Any]:
    """The dict of arrays a skill test receives.

    Keys (T+1 frames): ``base_pos`` (T+1, 3) world m; ``base_quat`` (T+1, 4) w, x, y, z;
    ``base_euler`` (T+1, 3) roll, pitch, yaw rad (roll and yaw unwrapped over time);
    ``base_rot_accum`` (T+1, 3) accumulated rotation about the body axes since frame 0, rad;
    ``base_lin_vel`` / ``base_ang_vel`` (T+1, 3) world frame; ``joint_pos`` (T+1, 12);
    ``foot_pos`` (T+1, 4, 3) world m; ``foot_height`` (T+1, 4) clearance of each end
    effector's lowest point, m; ``contacts`` (T+1, 4) bool; ``wheel_vel`` (T+1, 4) rad/s
    (zeros without wheels); ``phase`` (T+1,); ``dt``, ``duration_s``, ``standing_height``
    floats.
    """
    spec = spec or load_robot(reference.robot)
    q = np.asarray(reference.base_quat, dtype=float)
    euler = rotations.quat_to_euler(q)
    euler[:, 0] = np.unwrap(euler[:, 0])
    euler[:, 2] = np.unwrap(euler[:, 2])
    step = rotations.quat_to_rotvec(rotations.quat_mul(rotations.quat_conj(q[:-1]), q[1:]))
    accum = np.vstack([np.zeros((1, 3)), np.cumsum(step, axis=0)])
    n = reference.num_frames
    wheel = np.asarray(reference.wheel_vel, dtype=float)
    if wheel.size == 0:
        wheel = np.zeros((n, 4))
    return {
        "base_pos": np.asarray(reference.base_pos, dtype=float),
        "base_quat": q,
        "base_euler": euler,
        "base_rot_accum": accum,
        "base_lin_vel": np.asarray(reference.base_lin_vel, dtype=float),
        "base_ang_vel": np.asarray(reference.base_ang_vel, dtype=float),
        "joint_pos": np.asarray(reference.joint_pos, dtype=float),
        "foot_pos": np.asarray(reference.foot_pos, dtype=float),
        "foot_height": end_effector_clearance(reference, spec),
        "contacts": np.asarray(reference.contacts, dtype=bool),
        "wheel_vel": wheel,
        "phase": np.linspace(0.0, 1.0, n),
        "dt": float(reference.dt),
        "duration_s": float(reference.duration_s),
        "standing_height": float(spec.standing_height),
    }


def run_skill_tests(
    source: str, view: dict[str, Any], limits: SkillTestLimits | None = None
) -> SkillTestRun:
    """Evaluate every ``check_*`` function of ``source`` on ``view`` in the sandbox.

    Each function is called in its own sandboxed child (see
    :func:`reference_gen.sandbox.run_function`). Never raises for a bad program; problems
    come back in :attr:`SkillTestRun.error` (the program cannot be loaded) or per test as
    ``{"error": ...}``.
    """
    limits = limits or SkillTestLimits()
    problem = static_check(source)
    if problem is not None:
        return SkillTestRun(error=str(problem))
    arrays = {k: v for k, v in view.items() if isinstance(v, np.ndarray)}
    scalars = {k: float(v) for k, v in view.items() if not isinstance(v, np.ndarray)}
    box = SandboxLimits(cpu_s=limits.cpu_s, wall_s=limits.wall_s, memory_bytes=limits.memory_bytes)
    results: dict[str, dict[str, Any]] = {}
    for name in test_function_names(source)[:MAX_TESTS]:
        run = run_function(source, name, arrays, scalars=scalars, limits=box)
        if run.error is None:
            results[name] = _coerce(run.value)
            continue
        if run.error.function is None:  # the program itself could not be loaded or run
            return SkillTestRun(error=f"the skill-test program failed: {run.error}")
        results[name] = {"error": str(run.error)}
        if run.error.kind == "timeout":
            break  # the others would most likely time out too
    return SkillTestRun(results=results)


def _coerce(value: Any) -> dict[str, Any]:
    """A check's JSON return value as ``{"value", "passed", "message"}`` or ``{"error"}``."""
    if isinstance(value, bool):
        return {"value": 1.0 if value else -1.0, "passed": value, "message": ""}
    if not isinstance(value, list) or len(value) != 3:
        what = f"a list of {len(value)}" if isinstance(value, list) else type(value).__name__
        return {
            "error": f"a skill test must return (value: float, passed: bool, message: str), "
            f"got {what}"
        }
    v, passed, message = value
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return {"error": f"the value must be a number, got {type(v).__name__}"}
    v = float(v)
    if not math.isfinite(v):
        return {"error": f"the value must be finite, got {v}"}
    if not isinstance(message, str):
        message = json.dumps(message)
    return {"value": v, "passed": bool(passed), "message": message[:400]}


def _to_result(raw: dict[str, Any] | None, name: str) -> TestResult:
    if raw is None:
        return TestResult(0.0, True, f"skipped: {name} was not evaluated")
    if "error" in raw:
        return TestResult(0.0, True, f"skipped (the skill test is broken): {raw['error']}")
    value = float(raw.get("value", 0.0))
    return TestResult(value, bool(raw.get("passed")), str(raw.get("message", ""))[:400])


class SkillTestSuite:
    """A vetted skill-test program, evaluated once per reference and cached.

    Args:
        source: the unit-test proposer's program.
        spec: robot spec (loaded from each reference's robot when None).
        limits: sandbox limits of one evaluation.

    Raises:
        ValueError: the program fails the static check or defines no ``check_*`` function
            (the message is fit to be recorded in the transcript).
    """

    def __init__(
        self,
        source: str,
        spec: RobotSpec | None = None,
        limits: SkillTestLimits | None = None,
    ) -> None:
        problem = static_check(source)
        if problem is not None:
            raise ValueError(f"the skill-test program was rejected: {problem}")
        functions = test_function_names(source)[:MAX_TESTS]
        if not functions:
            raise ValueError(
                "the skill-test program defines no check_<name>(ref) function at top level"
            )
        self.source = source
        self.spec = spec
        self.limits = limits or SkillTestLimits()
        self.functions = tuple(functions)
        self._lock = threading.Lock()
        self._last: tuple[Reference, SkillTestRun] | None = None

    @property
    def names(self) -> tuple[str, ...]:
        """Report names of the tests (``skill_<name>``)."""
        return tuple(REPORT_PREFIX + f[len(CHECK_PREFIX) :] for f in self.functions)

    def evaluate(self, reference: Reference) -> SkillTestRun:
        """Run every test on ``reference`` (cached for the last reference seen)."""
        with self._lock:
            if self._last is not None and self._last[0] is reference:
                return self._last[1]
            run = run_skill_tests(self.source, reference_view(reference, self.spec), self.limits)
            self._last = (reference, run)
            return run

    def result(self, reference: Reference, function: str) -> TestResult:
        """The :class:`TestResult` of one ``check_*`` function on ``reference``."""
        run = self.evaluate(reference)
        if run.error is not None:
            return TestResult(0.0, True, f"skipped (the skill tests could not run): {run.error}")
        return _to_result(run.results.get(function), function)

    def extra_tests(self) -> dict[str, ExtraTest]:
        """The tests as ``extra_tests`` for ``check_program(..., config="C5")``."""

        def make(function: str) -> ExtraTest:
            return lambda reference: self.result(reference, function)

        return {
            name: make(function) for name, function in zip(self.names, self.functions, strict=True)
        }
