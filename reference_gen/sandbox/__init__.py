"""The trajectory-program sandbox: LLM-written programs run in a separate, isolated process.

A trajectory program (docs/design.md, "Trajectory program") is Python source defining, as functions
of the phase ``phi`` in [0, 1], ``base_position``, ``base_orientation``, ``foot_positions`` or
``joint_positions`` (both may be defined; both are sampled and returned), optionally
``wheel_velocities`` (wheeled robots only), and the constants ``DURATION``, ``CYCLIC`` and
``AERIAL``. :func:`run_program` executes it and samples every function at the given phases;
whatever goes wrong comes back as a :class:`ProgramError` in the :class:`SandboxResult`, never
as an exception, and the call never hangs.

Security model
--------------
The programs come from an LLM; some may be adversarial (by accident or by prompt injection).
Python offers no in-process sandbox, so the layer that must hold is the operating system's;
the Python-level layers are defence in depth and the source of good error messages.

1. **Static check** (:mod:`reference_gen.sandbox.static`, in the caller, nothing executed; one
   linear pass, bounded in nodes, attribute-chain depth and CPU time): the source must parse;
   only ``math`` and numpy's math modules may be imported; ``eval``, ``exec``, ``open``,
   ``__import__``, ``globals``, ``setattr`` ... are refused; so is every identifier starting
   with ``__`` wherever it appears (no special methods such as ``__array_interface__`` in a
   class body; a function program's class may define ``__init__`` and ``__call__``), any
   attribute starting with ``_``, frame / code attributes, ``.ctypes``,
   ``.tofile``, ``.data`` (an array's raw memory), setting ``.strides``, the ``x.resize``
   method, numpy's file IO and non-math parts, and ``str.format`` fields that read
   attributes or items.
2. **Restricted execution** (in the child): a small ``__builtins__`` (``print`` discards;
   ``getattr`` / ``hasattr`` take only exact ``str`` names and refuse the attributes above),
   an ``__import__`` handing out proxies of ``math`` and ``numpy`` without file IO, and a CPU
   timer that interrupts the program with a precise time-out message. The numpy proxy refuses
   routes to the raw memory of Python objects (``np.frombuffer`` / ``np.ndarray(buffer=...)``
   over an object array, an object dtype over bytes: forged object pointers would reach the
   real builtins) and hands out zeros where numpy leaves memory uninitialised (``np.empty``,
   a ufunc's ``where=``, ``np.pad(mode="empty")``; :mod:`.numpy_guards`). A function program
   (:meth:`Sandbox.run_function`, an ``IsolatedFunction``) may change attributes only of what
   it made itself, so that a serving child's namespaces share nothing that holds state
   (:mod:`.restricted`).
3. **OS isolation** (:mod:`reference_gen.sandbox.isolation`): a warm worker (``python -s -P``, a
   minimal environment without the caller's secrets and with a fixed hash seed, not dumpable, in
   its own network / IPC / UTS / mount namespaces) ``fork()``\\ s a fresh child per program
   which, before the program is loaded, takes its own process group, chroots into an empty
   read-only tmpfs, sets its resource limits, drops every capability and (as root) switches to
   uid/gid 65534 without supplementary groups, sets ``no_new_privs`` and installs a seccomp-BPF
   allow-list: the child can write its reply pipe, manage memory without executable mappings,
   use clocks, signals and futexes, and exit; every other system call (``open``, ``socket``,
   ``clone``, ``execve``, ``kill`` of others, ``ptrace``, ``mkdir``, ``unlink`` ...) fails with
   EPERM. The worker kills the child's process group at the end of each job and at the
   wall-clock limit; the child dies with its worker (pdeathsig); the caller kills and restarts a
   worker that stops answering. :meth:`Sandbox.isolation` lists the layers that are active;
   where seccomp is unavailable, programs are refused unless ``unsafe_no_isolation`` is set
   (``--unsafe-no-isolation``; one stderr line then says what is missing). On macOS the child
   keeps only its process group and resource limits (no namespaces, ``prctl`` or seccomp).
4. **Untrusted output**: the child sends a JSON header and raw float64 bytes (never a pickle),
   every reply's declared length is capped before it is read, and the caller re-checks every
   array's shape and finiteness and every constant's type.

numpy's C code imports its helpers through the calling program's ``__import__``; such imports
(not ``import`` statements) are let through for modules already loaded. The child cannot open
files, so numpy modules loaded lazily are imported by the worker in advance; a numpy function
that lazily imports something else fails inside the sandbox with an ``exception`` error. Runs
are serialised (one worker per :class:`Sandbox`). Long-lived children for code called every
env step (reward programs) are :class:`reference_gen.sandbox.isolated_function.IsolatedFunction`.

Modules. Both sides: :mod:`.policy` (what a program may use, the limits, the error kinds, the
shapes and limit messages) and :mod:`.framing` (the wire format). The caller's side:
:mod:`.api` (this package's public API, the one job path), :mod:`.static` (static check),
:mod:`.inputs` (a job's inputs, checked and packed), :mod:`.transport` (the worker process,
capped pipes), :mod:`.decode` (replies, re-checked), :mod:`.results` (what comes back) and
:mod:`.isolated_function` (a long-lived child for code called every env step). The worker
side, run as ``python -s -P reference_gen/sandbox/worker.py`` and importing only the standard
library and numpy: :mod:`.worker` (fork, limits, reap), :mod:`.jobs` (one path for both job
kinds), :mod:`.serving` (the long-lived child), :mod:`.restricted` (builtins, imports, numpy
proxy, CPU timer), :mod:`.numpy_guards` (what the numpy proxy holds in place of numpy's
raw- and uninitialised-memory entry points), :mod:`.violation_log` (what the program may not
use, recorded) and :mod:`.isolation` (the OS layer). Its modules load by their paths, so
neither this package nor ``reference_gen/__init__`` (which imports MuJoCo) runs in the worker.

Defaults (:class:`SandboxLimits`): 10 s of CPU, 15 s wall clock, 1 GiB of memory on top of the
interpreter's own footprint, 200 kB of source. A warm sandbox returns a 150-phase program in a
few milliseconds; the first call starts the worker (~0.1-0.3 s).
"""

from reference_gen.sandbox.api import (
    IsolationUnavailableError,
    Sandbox,
    isolation_report,
    require_isolation,
    run_function,
    run_program,
    set_unsafe_no_isolation,
    static_check,
)
from reference_gen.sandbox.policy import SandboxLimits
from reference_gen.sandbox.results import (
    FunctionResult,
    ProgramError,
    ProgramOutput,
    SandboxResult,
)

__all__ = [
    "FunctionResult",
    "IsolationUnavailableError",
    "ProgramError",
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
