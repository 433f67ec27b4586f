"""Validation of a trajectory program: kinematic executor, unit tests, skill tests, the report.

:func:`.check.check_program` runs a program in the sandbox, builds its reference with
:mod:`.executor` and scores it with :mod:`.unit_tests` (and any :mod:`.skill_tests`), returning
a :class:`.report.UnitTestReport`.
"""
