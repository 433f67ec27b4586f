"""MimicAgent reference generation: trajectory programs -> validated `Reference` files.

The stable API (DESIGN.md): :func:`check_program` runs a trajectory program in the sandbox,
builds the reference with the kinematic executor and runs the task-agnostic unit tests.
"""

from reference_gen.check import check_program
from reference_gen.report import ProgramError, TestResult, UnitTestReport
from reference_gen.unit_tests import CONFIGS, run_unit_tests

__all__ = [
    "CONFIGS",
    "ProgramError",
    "TestResult",
    "UnitTestReport",
    "check_program",
    "run_unit_tests",
]
