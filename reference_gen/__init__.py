"""MimicAgent reference generation: trajectory programs -> validated `Reference` files.

The stable API (DESIGN.md): :func:`check_program` runs a trajectory program in the sandbox,
builds the reference with the kinematic executor and runs the task-agnostic unit tests;
:func:`generate` drives the LLM harness (planner, coder, diagnosis, modifier).
"""

__all__: list[str] = []
