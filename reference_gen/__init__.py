"""MimicAgent reference generation: trajectory programs -> validated `Reference` files.

The stable API (docs/design.md): :func:`check_program` runs a trajectory program in the sandbox,
builds the reference with the kinematic executor and runs the task-agnostic unit tests;
:func:`generate` runs the LLM harness (planner, coder, repair loop) from a skill prompt to a
saved reference and returns a :class:`GenerationResult`.
"""

from reference_gen.harness import GenerationResult, generate
from reference_gen.sandbox.results import ProgramError
from reference_gen.validation.check import check_program
from reference_gen.validation.report import TestResult, UnitTestReport
from reference_gen.validation.unit_tests import CONFIGS, run_unit_tests

__all__ = [
    "CONFIGS",
    "GenerationResult",
    "ProgramError",
    "TestResult",
    "UnitTestReport",
    "check_program",
    "generate",
    "run_unit_tests",
]
