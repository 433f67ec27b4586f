"""MimicAgent reference generation: trajectory programs -> validated `Reference` files.

The stable API (docs/design.md): :func:`check_program` runs a trajectory program in the sandbox,
builds the reference with the kinematic executor and runs the task-agnostic unit tests;
:func:`generate` runs the LLM harness (planner, coder, repair loop) from a skill prompt to a
saved reference and returns a :class:`GenerationResult` (the run's one record: its
:class:`Attempt` list, calls and transcript); :func:`run_generation` runs a
:class:`GenerationRequest` built beforehand (what :func:`generate` builds from its keywords).
"""

from reference_gen.harness import (
    Attempt,
    GenerationOptions,
    GenerationRequest,
    GenerationResult,
    generate,
    run_generation,
)
from reference_gen.sandbox.results import ProgramError
from reference_gen.validation.check import check_program
from reference_gen.validation.report import TestResult, UnitTestReport
from reference_gen.validation.unit_tests import CONFIGS, run_unit_tests

__all__ = [
    "CONFIGS",
    "Attempt",
    "GenerationOptions",
    "GenerationRequest",
    "GenerationResult",
    "ProgramError",
    "TestResult",
    "UnitTestReport",
    "check_program",
    "generate",
    "run_generation",
    "run_unit_tests",
]
