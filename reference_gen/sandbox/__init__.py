"""The trajectory-program sandbox: static check, warm isolated worker, pipe transport, replies.

The public API (:class:`Sandbox`, :func:`run_program`, :func:`run_function`,
:func:`static_check`, the limits and result types) is defined in :mod:`.api` and importable
from here. The worker side (:mod:`.worker`, :mod:`.isolation`) runs as ``python -I
reference_gen/sandbox/worker.py``: it is loaded by its file path, so neither this package nor
``reference_gen/__init__`` (which imports MuJoCo) runs in the worker.
"""

from reference_gen.sandbox.api import (
    FunctionResult,
    IsolationUnavailableError,
    ProgramOutput,
    Sandbox,
    SandboxLimits,
    SandboxResult,
    isolation_report,
    require_isolation,
    run_function,
    run_program,
    set_unsafe_no_isolation,
    static_check,
)

__all__ = [
    "FunctionResult",
    "IsolationUnavailableError",
    "ProgramOutput",
    "Sandbox",
    "SandboxLimits",
    "SandboxResult",
    "isolation_report",
    "require_isolation",
    "run_function",
    "run_program",
    "set_unsafe_no_isolation",
    "static_check",
]
