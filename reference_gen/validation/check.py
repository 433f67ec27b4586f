"""`check_program`: execute a trajectory program and run the unit tests on its reference."""

from __future__ import annotations

import time
from collections.abc import Mapping

from mimic_envs.references.skill_names import skill_name_error
from reference_gen.sandbox import SandboxLimits, isolation_report
from reference_gen.validation.executor import execute_program
from reference_gen.validation.report import UnitTestReport
from reference_gen.validation.settings import CONFIGS
from reference_gen.validation.unit_tests import (
    DEFAULT_CONFIG,
    ExtraTest,
    UnitTestSettings,
    run_unit_tests,
)


def check_program(
    source: str,
    robot: str,
    frames: int | None = None,
    aerial: bool | None = None,
    *,
    config: str = DEFAULT_CONFIG,
    skill: str = "Custom",
    meta: dict | None = None,
    extra_tests: Mapping[str, ExtraTest] | None = None,
    settings: UnitTestSettings | None = None,
    limits: SandboxLimits | None = None,
) -> UnitTestReport:
    """Execute ``source`` in the sandbox, build its reference and run the unit tests.

    Never raises for a bad program: syntax errors, forbidden imports, exceptions, time-outs,
    bad shapes, unreachable foot targets and the executor's structural refusals (a cyclic
    motion that does not close, a jump between frames, both leg functions, wheel speeds for
    a robot without wheels) come back as ``report.error`` (with ``report.passed`` False),
    under every configuration, ready to be fed to the diagnosis agent.

    Args:
        source: trajectory-program source (contract in docs/design.md).
        robot: ``"go2"`` or ``"go2w"``.
        frames: keyframes to sample (T+1); None: one per control step of the envs, at
            least 150 (:func:`~reference_gen.validation.executor.default_frames`). Fewer
            than one per control step warns (``UserWarning``) and goes on.
        aerial: override the program's ``AERIAL`` constant.
        config: unit-test configuration ``"C0"`` ... ``"C7"`` (C6 / C7 add the slip, joint
            speed and dynamic-plausibility tests; their figures are reported under every
            configuration in ``report.figures``).
        skill: CamelCase name stored in the reference's meta.
        meta: extra provenance for the reference's meta.
        extra_tests: skill-specific tests used under C5.
        settings: unit-test thresholds.
        limits: sandbox limits.

    Returns:
        The report; ``report.reference`` holds the reference (with the report in
        ``meta["unit_tests"]``) whenever the program executed. ``report.isolation`` lists the
        sandbox's active OS isolation layers (seccomp, unprivileged uid, namespaces, ...).

    Raises:
        ValueError: a bad argument (unknown configuration or robot, a ``skill`` that is not
            CamelCase, ``frames`` below 2), before the program runs.
    """
    _check_arguments(config, skill)
    t0 = time.perf_counter()
    result = execute_program(
        source, robot, frames=frames, skill=skill, aerial=aerial, meta=meta, limits=limits
    )
    layers = isolation_report()["layers"]
    timings = dict(result.timings_ms)
    if result.error is not None or result.reference is None:
        timings["total"] = (time.perf_counter() - t0) * 1e3
        return UnitTestReport(
            passed=False,
            score=0.0,
            config=config,
            error=result.error,
            timings_ms=timings,
            isolation=layers,
        )
    t1 = time.perf_counter()
    report = run_unit_tests(result.reference, config, settings=settings, extra_tests=extra_tests)
    timings["unit_tests"] = (time.perf_counter() - t1) * 1e3
    timings["total"] = (time.perf_counter() - t0) * 1e3
    report.timings_ms = timings
    report.isolation = layers
    report.reference = result.reference.with_meta(unit_tests=report.to_dict())
    return report


def _check_arguments(config: str, skill: str) -> None:
    """Refuse a configuration or skill name the run could not use, before the program runs."""
    if config not in CONFIGS:
        raise ValueError(
            f"unknown unit-test configuration {config!r}; choose one of {', '.join(CONFIGS)}"
        )
    problem = skill_name_error(skill)
    if problem is not None:
        raise ValueError(problem)
