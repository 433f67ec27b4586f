"""C5: skill-specific unit tests written by the unit-test proposer, run sandboxed.

The unit_test_proposer agent (paper, "Unit Test Ablation", configuration C5) writes a small
program defining one to a few functions ``check_<name>(ref) -> (value, passed, message)``
over a read-only dict of reference arrays (:func:`reference_view` documents the keys). This
module turns such a program into ``extra_tests`` for
:func:`reference_gen.check_program` / :func:`reference_gen.run_unit_tests`.

The program is LLM-written, so it is never executed in the caller's process:

1. :func:`reference_gen.sandbox.static_check` vets it first (imports, forbidden names,
   private attributes, numpy file IO), exactly as for trajectory programs;
2. every evaluation runs in a fresh ``python -I`` child process (this very file, run as a
   script) that reads one JSON job from stdin, drops its stdio, caps CPU time, memory, file
   size, open files and processes with ``setrlimit``, executes the program with a whitelist
   of builtins and an ``__import__`` that hands out only ``math`` and ``numpy``, and writes a
   JSON reply (numbers and strings only, never a pickle);
3. the caller kills the child at the wall-clock limit.

A skill test that cannot be evaluated (it raises, times out, or returns something other than
``(value, passed, message)``) is reported as *skipped*: value 0, passed, with the reason in
its message, so a broken LLM-written test never blocks an otherwise valid trajectory.

This file imports only the standard library and numpy at module level, because it is also the
child's script.
"""

from __future__ import annotations

import ast
import contextlib
import json
import math
import os
import subprocess
import sys
import threading
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from mimic_envs.references import Reference
    from mimic_envs.robots import RobotSpec
    from reference_gen.report import TestResult
    from reference_gen.unit_tests import ExtraTest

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
    """CPU seconds for loading the program and running all its checks."""
    wall_s: float = 20.0
    """Wall-clock limit, s (includes the child's start-up, ~0.2 s); the child is killed after."""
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
    tree = ast.parse(source)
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
    from mimic_envs import rotations
    from mimic_envs.robots import load as load_robot
    from reference_gen.unit_tests import end_effector_clearance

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


def _encode_view(view: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in view.items():
        if isinstance(v, np.ndarray):
            kind = "bool" if v.dtype == bool else "float"
            out[k] = {"kind": kind, "data": v.tolist()}
        else:
            out[k] = {"kind": "scalar", "data": float(v)}
    return out


def run_skill_tests(
    source: str, view: dict[str, Any], limits: SkillTestLimits | None = None
) -> SkillTestRun:
    """Evaluate every ``check_*`` function of ``source`` on ``view`` in a sandboxed child.

    Never raises for a bad program; problems come back in :attr:`SkillTestRun.error` or per
    test as ``{"error": ...}``.
    """
    from reference_gen.sandbox import static_check

    limits = limits or SkillTestLimits()
    problem = static_check(source)
    if problem is not None:
        return SkillTestRun(error=str(problem))
    job = {
        "source": source,
        "view": _encode_view(view),
        "max_tests": MAX_TESTS,
        "limits": {"cpu_s": limits.cpu_s, "memory_bytes": limits.memory_bytes},
    }
    env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "OMP_NUM_THREADS": "1"}
    try:
        proc = subprocess.run(
            [sys.executable, "-I", os.path.abspath(__file__), "--child"],
            input=json.dumps(job).encode(),
            capture_output=True,
            timeout=limits.wall_s,
            env=env,
            check=False,
        )
    except subprocess.TimeoutExpired:
        return SkillTestRun(
            error=f"the skill tests exceeded the wall-clock limit of {limits.wall_s:g} s"
        )
    except OSError as exc:
        return SkillTestRun(error=f"could not start the skill-test sandbox: {exc}")
    try:
        reply = json.loads(proc.stdout.decode("utf-8", errors="replace"))
    except json.JSONDecodeError:
        how = f"signal {-proc.returncode}" if proc.returncode < 0 else f"exit {proc.returncode}"
        return SkillTestRun(
            error=f"the skill-test sandbox ended without a reply ({how}); the tests may have "
            "exceeded the CPU or memory limit"
        )
    if not isinstance(reply, dict):
        return SkillTestRun(error="the skill-test sandbox sent a malformed reply")
    if not reply.get("ok"):
        return SkillTestRun(error=str(reply.get("error", "unknown error")))
    results = reply.get("results")
    if not isinstance(results, dict):
        return SkillTestRun(error="the skill-test sandbox sent a malformed reply")
    return SkillTestRun(results={str(k): v for k, v in results.items() if isinstance(v, dict)})


def _to_result(raw: dict[str, Any] | None, name: str) -> TestResult:
    from reference_gen.report import TestResult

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
        from reference_gen.sandbox import static_check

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
        from reference_gen.report import TestResult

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


# --------------------------------------------------------------------------- child side

_SAFE_BUILTINS: tuple[str, ...] = (
    "abs", "all", "any", "bool", "dict", "divmod", "enumerate", "filter", "float", "format",
    "frozenset", "int", "isinstance", "len", "list", "map", "max", "min", "next", "pow", "range",
    "repr", "reversed", "round", "set", "slice", "sorted", "str", "sum", "tuple", "zip",
    "True", "False", "None", "ArithmeticError", "AssertionError", "Exception", "IndexError",
    "KeyError", "StopIteration", "TypeError", "ValueError", "ZeroDivisionError",
)  # fmt: skip


class _CpuLimit(BaseException):
    """Raised in the child when the CPU budget is spent."""


def _child_limits(limits: dict[str, Any], keep_fd: int) -> None:
    import resource
    import signal

    def on_prof(signum: int, frame: Any) -> None:
        raise _CpuLimit()

    signal.signal(signal.SIGPROF, on_prof)
    signal.setitimer(signal.ITIMER_PROF, float(limits["cpu_s"]), 0.05)
    try:
        with open("/proc/self/statm", "rb") as f:
            base = int(f.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        base = 0
    cpu = math.ceil(float(limits["cpu_s"])) + 2
    for res, value in (
        (resource.RLIMIT_CORE, 0),
        (resource.RLIMIT_CPU, cpu),
        (resource.RLIMIT_AS, base + int(limits["memory_bytes"]) if base else -1),
        (resource.RLIMIT_FSIZE, 0),
        (resource.RLIMIT_NOFILE, keep_fd + 1),
        (resource.RLIMIT_NPROC, 0),
    ):
        if value < 0:
            continue
        with contextlib.suppress(ValueError, OSError):  # e.g. a hard limit already lower
            resource.setrlimit(res, (value, value))


def _child_import(
    name: str, globals: Any = None, locals: Any = None, fromlist: Any = (), level: int = 0
) -> Any:
    top = str(name).partition(".")[0]
    if level == 0 and top in ("math", "numpy"):
        return __import__(name, globals, locals, fromlist, level)
    raise ImportError(
        f"import of {name!r} is not allowed: skill tests may import only math and numpy"
    )


def _decode_view(raw: dict[str, Any]) -> Any:
    import types

    view: dict[str, Any] = {}
    for k, item in raw.items():
        if item["kind"] == "scalar":
            view[k] = float(item["data"])
        else:
            arr = np.array(item["data"], dtype=bool if item["kind"] == "bool" else float)
            arr.setflags(write=False)
            view[k] = arr
    return types.MappingProxyType(view)


def _coerce(value: Any) -> dict[str, Any]:
    if isinstance(value, (bool, np.bool_)):
        return {"value": 1.0 if value else -1.0, "passed": bool(value), "message": ""}
    if not isinstance(value, (tuple, list)) or len(value) != 3:
        return {
            "error": "a skill test must return (value: float, passed: bool, message: str), "
            f"got {type(value).__name__}"
        }
    v, passed, message = value
    try:
        v = float(v)
    except (TypeError, ValueError):
        return {"error": f"the value must be a number, got {type(v).__name__}"}
    if not math.isfinite(v):
        return {"error": f"the value must be finite, got {v}"}
    return {"value": v, "passed": bool(passed), "message": str(message)[:400]}


def _child_run(job: dict[str, Any]) -> dict[str, Any]:
    import builtins

    safe = {n: getattr(builtins, n) for n in _SAFE_BUILTINS if hasattr(builtins, n)}
    safe["__import__"] = _child_import
    safe["print"] = lambda *a, **k: None
    g: dict[str, Any] = {"__builtins__": safe, "__name__": "skill_tests"}
    try:
        exec(compile(job["source"], "<skill_tests>", "exec", dont_inherit=True), g)
    except _CpuLimit:
        return {"ok": False, "error": "the skill-test program exceeded its CPU-time limit"}
    except BaseException as exc:
        return {"ok": False, "error": f"the skill-test program raised {type(exc).__name__}: {exc}"}
    view = _decode_view(job["view"])
    names = [n for n in g if n.startswith(CHECK_PREFIX) and callable(g[n])]
    results: dict[str, Any] = {}
    for name in names[: int(job.get("max_tests", MAX_TESTS))]:
        try:
            results[name] = _coerce(g[name](view))
        except _CpuLimit:
            results[name] = {"error": "exceeded the CPU-time limit"}
            break
        except BaseException as exc:
            results[name] = {"error": f"{name}(ref) raised {type(exc).__name__}: {exc}"}
    return {"ok": True, "results": results}


def _child_main() -> None:
    """Entry point of the child process: one job from stdin, one JSON reply on stdout."""
    job = json.loads(sys.stdin.buffer.read())
    out_fd = os.dup(1)
    devnull = os.open(os.devnull, os.O_RDWR)
    for fd in (0, 1, 2):
        os.dup2(devnull, fd)
    os.close(devnull)
    _child_limits(job["limits"], out_fd)
    try:
        reply = _child_run(job)
    except BaseException as exc:  # anything left is a sandbox failure
        reply = {"ok": False, "error": f"the skill-test sandbox failed: {type(exc).__name__}"}
    data = json.dumps(reply).encode()
    view = memoryview(data)
    while view:
        view = view[os.write(out_fd, view) :]
    os._exit(0)


if __name__ == "__main__" and sys.argv[1:] == ["--child"]:
    _child_main()
