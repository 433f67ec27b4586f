"""Tests of the trajectory-program sandbox: good programs, and a planted bad one per error kind."""

from __future__ import annotations

import os
import textwrap
import threading
import time

import numpy as np
import pytest

from reference_gen.sandbox import (
    FunctionResult,
    ProgramOutput,
    Sandbox,
    SandboxLimits,
    SandboxResult,
    run_function,
    run_program,
    static_check,
)
from reference_gen.sandbox.policy import ERROR_KINDS

PHASES = np.linspace(0.0, 1.0, 150)

HEADER = """\
import math
import numpy as np

DURATION = 2.0
CYCLIC = True
AERIAL = False
"""

STAND = (
    HEADER
    + """
def base_position(phi):
    return (0.0, 0.0, 0.3)

def base_orientation(phi):
    return np.zeros(3)

def foot_positions(phi):
    return np.array([
        [0.19, 0.142, -0.28],
        [0.19, -0.142, -0.28],
        [-0.19, 0.142, -0.28],
        [-0.19, -0.142, -0.28],
    ])
"""
)

JOINTS = (
    HEADER
    + """
def base_position(phi):
    return [0.0, 0.0, 0.3 + 0.02 * math.sin(2 * math.pi * phi)]

def base_orientation(phi):
    return [0.0, 0.0, 0.0]

def joint_positions(phi):
    leg = [0.0, 0.8 + 0.1 * math.sin(2 * math.pi * phi), -1.5]
    return np.array(leg * 4)
"""
)

WHEELS = (
    STAND
    + """
def wheel_velocities(phi):
    return np.full(4, 3.0 * phi)
"""
)

FAST = SandboxLimits(cpu_s=1.0, wall_s=2.0)


@pytest.fixture(scope="module")
def sandbox():
    with Sandbox() as sb:
        sb.start()
        yield sb


def stand_with(**replace: str) -> str:
    """The standing program with some top-level definitions replaced by new source.

    Constants (upper-case names) are replaced line by line; functions as whole ``def`` blocks.
    """
    src = STAND
    for name, new in replace.items():
        if name.isupper():
            old = next(ln for ln in src.splitlines() if ln.startswith(f"{name} ="))
            src = src.replace(old, new)
            continue
        start = src.index(f"def {name}(")
        end = src.find("\ndef ", start + 1)
        end = len(src) if end < 0 else end + 1
        src = src[:start] + textwrap.dedent(new).strip() + "\n" + src[end:]
    return src


def last_line(src: str) -> int:
    return len(src.splitlines())


def assert_error(result: SandboxResult, kind: str, *phrases: str, line: int | None = None):
    assert kind in ERROR_KINDS
    assert not result.ok
    assert result.output is None
    assert result.error is not None, result
    assert result.error.kind == kind, result.error
    for phrase in phrases:
        assert phrase.lower() in result.error.message.lower(), result.error
    if line is not None:
        assert result.error.line == line, result.error


def assert_still_works(sb: Sandbox) -> None:
    assert sb.run(STAND, PHASES).ok


# --------------------------------------------------------------------------- good programs


def test_standing_program(sandbox):
    result = sandbox.run(STAND, PHASES)
    assert result.ok, result.error
    out = result.output
    assert isinstance(out, ProgramOutput)
    assert out.phases.shape == (150,)
    np.testing.assert_array_equal(out.phases, PHASES)
    assert out.base_position.shape == (150, 3)
    assert out.base_orientation.shape == (150, 3)
    assert out.foot_positions is not None and out.foot_positions.shape == (150, 4, 3)
    assert out.joint_positions is None
    assert out.wheel_velocities is None
    np.testing.assert_allclose(out.base_position, np.tile([0.0, 0.0, 0.3], (150, 1)))
    np.testing.assert_allclose(out.base_orientation, 0.0)
    np.testing.assert_allclose(out.foot_positions[:, 1], np.tile([0.19, -0.142, -0.28], (150, 1)))
    assert out.duration == 2.0 and out.cyclic is True and out.aerial is False
    assert out.base_position.dtype == np.float64
    assert {"startup", "sampling"} <= set(result.timings_ms)


def test_joint_positions_program(sandbox):
    result = sandbox.run(JOINTS, PHASES)
    assert result.ok, result.error
    out = result.output
    assert out.foot_positions is None
    assert out.joint_positions.shape == (150, 12)
    np.testing.assert_allclose(out.joint_positions[:, 2], -1.5)
    np.testing.assert_allclose(out.base_position[:, 2], 0.3 + 0.02 * np.sin(2 * np.pi * PHASES))


def test_both_foot_and_joint_positions_are_returned(sandbox):
    src = STAND + "\ndef joint_positions(phi):\n    return np.zeros(12)\n"
    result = sandbox.run(src, PHASES)
    assert result.ok, result.error
    assert result.output.foot_positions.shape == (150, 4, 3)
    assert result.output.joint_positions.shape == (150, 12)


def test_wheels(sandbox):
    result = sandbox.run(WHEELS, PHASES, wheels=True)
    assert result.ok, result.error
    np.testing.assert_allclose(result.output.wheel_velocities, np.outer(3.0 * PHASES, np.ones(4)))
    # legged robot: wheel_velocities is ignored, even when wrong
    bad = STAND + "\ndef wheel_velocities(phi):\n    return [1.0, 2.0]\n"
    result = sandbox.run(bad, PHASES, wheels=False)
    assert result.ok and result.output.wheel_velocities is None
    # wheeled robot without wheel_velocities: fine, None
    result = sandbox.run(STAND, PHASES, wheels=True)
    assert result.ok and result.output.wheel_velocities is None
    # wheeled robot, wrong shape
    result = sandbox.run(bad, PHASES, wheels=True)
    assert_error(result, "bad_shape", "wheel_velocities", "(4,)", "(2,)")


def test_allowed_imports_and_numpy_math(sandbox):
    src = (
        "from math import pi, sin\nimport numpy.linalg as la\nfrom numpy import linalg\n"
        "from numpy.linalg import norm\nimport numpy\n"
        + STAND.replace("return (0.0, 0.0, 0.3)", "return (0.0, 0.0, 0.3 + 0 * norm([sin(pi)]))")
        + "\nassert la.norm([3, 4]) == 5 == linalg.norm(numpy.array([3, 4]))\n"
        "try:\n    np.random.default_rng(0).normal(size=3)\nexcept Exception:\n    raise\n"
        "print('prints are discarded')\n"
    )
    result = sandbox.run(src, PHASES)
    assert result.ok, result.error


@pytest.mark.parametrize(
    "expr",
    [
        "repr(np.zeros(3))",  # numpy's C code imports its helpers lazily
        "f'{np.zeros(3)}'",
        "np.zeros(3, dtype=np.float32).sum()",
        "np.percentile([1.0, 2.0, 3.0], 50)",
        "np.polyfit([0, 1, 2], [0, 1, 4], 2)",
        "np.interp(0.3, [0, 1], [0, 2])",
        "np.random.default_rng().normal(size=3)",
        "np.polynomial.Polynomial([1, 2])(3)",
        "np.polynomial.Polynomial.fit([0, 1, 2], [0, 1, 4], 2).convert().coef",
        "np.polynomial.Chebyshev([1, 2]).domain + np.polynomial.polynomial.polyx",
        "np.einsum('ij,jk->ik', np.eye(3), np.eye(3), optimize=True)",
        "np.typecodes['Float'] + str(np.sctypeDict['float64'])",
    ],
)
def test_numpy_functions_work_in_the_child(sandbox, expr):
    result = sandbox.run(STAND + f"\nX = {expr}\n", PHASES)
    assert result.ok, result.error


def test_a_trajectory_program_leaves_nothing_for_the_next_job(sandbox):
    """A trajectory program runs once, in a child of its own: what it changes on the numpy
    proxy or numpy's global generator is gone for the next job (whose generator starts from
    the same seed)."""
    tagged = sandbox.run(STAND + "\nnp.tag_5c1e = np.random.rand()\nnp.random.seed(7)\n", PHASES)
    assert tagged.ok, tagged.error
    src = STAND + "\nassert not hasattr(np, 'tag_5c1e')\nX = np.random.rand()\n"
    src += "assert X == np.random.RandomState(0).rand(), X\n"
    result = sandbox.run(src, PHASES)
    assert result.ok, result.error


def test_worker_gets_no_secrets(monkeypatch):
    monkeypatch.setenv("ANTHROPIC_API_KEY", "sk-secret-for-test")
    with Sandbox() as sb:
        sb.start()
        try:
            with open(f"/proc/{sb._worker.proc.pid}/environ", "rb") as f:
                environ = f.read()
        except PermissionError:
            pytest.skip("the worker is not dumpable: only root can read its environ")
    assert b"sk-secret-for-test" not in environ
    assert b"OPENBLAS_NUM_THREADS=1" in environ


def test_warm_run_is_fast(sandbox):
    sandbox.run(STAND, PHASES)
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        result = sandbox.run(STAND, PHASES)
        times.append((time.perf_counter() - t0) * 1e3)
        assert result.ok
        assert result.timings_ms["startup"] == 0.0
    print(f"warm 150-phase run: best {min(times):.1f} ms, median {np.median(times):.1f} ms")
    assert np.median(times) < 500.0


def test_cold_start_and_run_program():
    with Sandbox() as sb:
        t0 = time.perf_counter()
        result = sb.run(STAND, PHASES)
        cold = (time.perf_counter() - t0) * 1e3
        assert result.ok and result.timings_ms["startup"] > 0.0
        print(f"cold 150-phase run: {cold:.1f} ms (startup {result.timings_ms['startup']:.1f} ms)")
    result = run_program(JOINTS, PHASES)
    assert result.ok, result.error
    result = run_program("import os", PHASES)
    assert_error(result, "forbidden_import", "'os'")


def test_concurrent_use_from_threads(sandbox):
    results: list[SandboxResult] = []
    lock = threading.Lock()

    def work(src: str) -> None:
        for _ in range(5):
            r = sandbox.run(src, PHASES)
            with lock:
                results.append(r)
            r2 = run_program(src, PHASES)
            with lock:
                results.append(r2)

    threads = [threading.Thread(target=work, args=(s,)) for s in (STAND, JOINTS)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=60)
    assert len(results) == 20
    assert all(r.ok for r in results), [r.error for r in results if not r.ok]
    assert sum(r.output.joint_positions is not None for r in results) == 10


# --------------------------------------------------------------------------- static errors


def test_syntax_error(sandbox):
    src = STAND + "\ndef broken(phi)\n    return 1\n"
    line = src.splitlines().index("def broken(phi)") + 1
    assert_error(sandbox.run(src, PHASES), "syntax", "syntaxerror", line=line)
    err = static_check(src)
    assert err is not None and err.kind == "syntax" and err.line == line


def test_compile_time_syntax_error(sandbox):
    # parses, but the compiler rejects it: caught inside the child
    result = sandbox.run("return 3\n" + STAND, PHASES)
    assert_error(result, "syntax", "outside function", line=1)
    assert_still_works(sandbox)


def test_source_too_large(sandbox):
    src = STAND + "#" * 300_000
    assert_error(sandbox.run(src, PHASES), "syntax", "limit of 200000 bytes")


@pytest.mark.parametrize("module", ["os", "subprocess", "socket", "sys", "importlib", "ctypes"])
def test_forbidden_import(sandbox, module):
    src = f"import {module}\n" + STAND
    assert_error(sandbox.run(src, PHASES), "forbidden_import", f"'{module}'", "math", line=1)
    src = STAND + f"\nfrom {module} import path\n"
    assert_error(sandbox.run(src, PHASES), "forbidden_import", f"'{module}'")


def test_forbidden_numpy_submodule_import(sandbox):
    assert_error(sandbox.run("import numpy.lib\n" + STAND, PHASES), "forbidden_import", "numpy.lib")
    assert_error(
        sandbox.run("from numpy import save\n" + STAND, PHASES), "forbidden_call", "file access"
    )
    assert_error(sandbox.run("from . import x\n" + STAND, PHASES), "forbidden_import", "relative")


@pytest.mark.parametrize(
    ("snippet", "phrase"),
    [
        ("open('/etc/passwd')", "open()"),
        ("__import__('os')", "__import__"),
        ("eval('1+1')", "eval()"),
        ("exec('x = 1')", "exec()"),
        ("compile('1', 'f', 'eval')", "compile()"),
        ("globals()", "globals()"),
        ("().__class__.__base__.__subclasses__()", "__class__"),
        ("(lambda: 0).__globals__", "__globals__"),
        ("__builtins__", "__builtins__"),
        ("getattr((), '__class__')", "__class__"),
        ("(x for x in ()).gi_frame.f_back", "gi_frame"),
        ("np.save('/tmp/x.npy', np.zeros(3))", "file access"),
        ("np.load('/etc/passwd')", "file access"),
        ("np.loadtxt('/etc/passwd')", "file access"),
        ("np.fromfile('/etc/passwd')", "file access"),
        ("np.zeros(3).tofile('/tmp/x')", "tofile"),
        ("np.lib.npyio", "numpy.lib"),
        ("np.ctypeslib", "numpy.ctypeslib"),
        ("np.zeros(3).ctypes", "ctypes"),
        ("np._core", "_core"),
        ("np.random.seed.func_dict", "func_dict"),
        ("np.random.seed.func_closure", "func_closure"),
        ("np.random.seed.func_defaults", "func_defaults"),
        ("np.random.get_bit_generator()", "numpy.random.get_bit_generator"),
        ("np.random.set_bit_generator", "numpy.random.set_bit_generator"),
    ],
)
def test_forbidden_call_static(sandbox, snippet, phrase):
    src = STAND + f"\nx = {snippet}\n"
    line = len(src.splitlines())
    result = sandbox.run(src, PHASES)
    assert_error(result, "forbidden_call", phrase, line=line)
    assert static_check(src) == result.error


def test_forbidden_call_at_runtime(sandbox):
    # dynamic attribute names and aliases the static check cannot see
    src = STAND + "\nm = np\nf = m.save\n"
    assert_error(
        sandbox.run(src, PHASES), "forbidden_call", "numpy.save", "file access", line=last_line(src)
    )
    src = STAND + "\nname = '__cl' + 'ass__'\nc = getattr((), name)\n"
    assert_error(sandbox.run(src, PHASES), "forbidden_call", "__class__", line=last_line(src))
    # a swallowed violation is still reported
    src = STAND + "\ntry:\n    m = np\n    m.load('/etc/passwd')\nexcept:\n    pass\n"
    assert_error(sandbox.run(src, PHASES), "forbidden_call", "numpy.load")
    # numpy's non-math submodules are not in the proxy
    src = STAND + "\nm = np\nt = m.testing\n"
    assert_error(sandbox.run(src, PHASES), "forbidden_call", "numpy.testing")
    assert_still_works(sandbox)


def test_unavailable_builtin_is_explained(sandbox):
    src = STAND + "\nT = type(1)\n"
    assert_error(
        sandbox.run(src, PHASES), "exception", "NameError", "not available", line=last_line(src)
    )


# --------------------------------------------------------------------------- runtime errors


def test_missing_function(sandbox):
    src = STAND.replace("def base_orientation(phi):", "def base_orient(phi):")
    assert_error(sandbox.run(src, PHASES), "missing_function", "base_orientation", "DURATION")
    src = STAND.replace("def foot_positions(phi):", "def feet(phi):")
    assert_error(sandbox.run(src, PHASES), "missing_function", "foot_positions", "joint_positions")
    src = STAND.replace("CYCLIC = True\n", "")
    result = sandbox.run(src, PHASES)
    assert_error(result, "missing_function", "CYCLIC", "must define")
    assert result.error.function == "CYCLIC"
    src = STAND + "\nbase_position = (0, 0, 0.3)\n"
    assert_error(sandbox.run(src, PHASES), "missing_function", "base_position", "not a function")


@pytest.mark.parametrize(
    ("replacement", "phrases", "line"),
    [
        ("DURATION = -1.0", ("DURATION", "positive"), 4),
        ("DURATION = 0", ("DURATION", "positive"), 4),
        ("DURATION = '2 s'", ("DURATION", "positive number", "str"), 4),
        ("DURATION = float('nan')", ("DURATION", "finite"), 4),
        ("DURATION = 120.0", ("DURATION", "between 0.1 and 60"), 4),
        ("DURATION = 5e-324", ("DURATION", "between 0.1 and 60"), 4),
        ("DURATION = True", ("DURATION", "bool"), 4),
        ("CYCLIC = 1", ("CYCLIC", "True or False"), 5),
        ("AERIAL = 'no'", ("AERIAL", "True or False"), 6),
    ],
)
def test_bad_constant(sandbox, replacement, phrases, line):
    name = replacement.split(" ")[0]
    src = stand_with(**{name: replacement})
    assert_error(sandbox.run(src, PHASES), "bad_constant", *phrases, line=line)


def test_numpy_constants_are_accepted(sandbox):
    src = stand_with(DURATION="DURATION = np.float64(1.5)", CYCLIC="CYCLIC = np.bool_(False)")
    result = sandbox.run(src, PHASES)
    assert result.ok, result.error
    assert result.output.duration == 1.5 and result.output.cyclic is False


def test_exception_while_sampling(sandbox):
    src = stand_with(
        base_position="""
        def base_position(phi):
            if phi > 0.5:
                raise ValueError("too far")
            return (0.0, 0.0, 0.3)
        """
    )
    result = sandbox.run(src, PHASES)
    assert_error(result, "exception", "ValueError", "too far", "base_position", "phi=0.5034")
    assert result.error.line == src.splitlines().index('        raise ValueError("too far")') + 1
    assert result.error.function == "base_position"
    assert_still_works(sandbox)


def test_exception_in_helper_points_at_the_failing_line(sandbox):
    src = STAND + "\ndef helper(x):\n    return [1, 2][x]\n"
    src = src.replace("return np.zeros(3)", "return np.zeros(3) + helper(int(phi * 3))")
    line = src.splitlines().index("    return [1, 2][x]") + 1
    assert_error(sandbox.run(src, PHASES), "exception", "IndexError", "base_orientation", line=line)


def test_exception_at_top_level(sandbox):
    src = STAND + "\nX = 1 / 0\n"
    assert_error(
        sandbox.run(src, PHASES), "exception", "ZeroDivisionError", "top-level", line=last_line(src)
    )


def test_cpu_timeout(sandbox):
    src = STAND.replace("return (0.0, 0.0, 0.3)", "while True:\n        pass")
    t0 = time.perf_counter()
    result = sandbox._run(src, PHASES, wheels=False, limits=SandboxLimits(cpu_s=1, wall_s=5))
    assert time.perf_counter() - t0 < 4.0
    assert_error(result, "timeout", "CPU-time limit of 1 s", "base_position(phi=0)")
    loop = src.splitlines().index("    while True:") + 1
    assert result.error.line in (loop, loop + 1)
    assert_still_works(sandbox)


def test_cpu_timeout_cannot_be_swallowed(sandbox):
    src = (
        STAND
        + "\nwhile True:\n    try:\n        while True:\n            pass\n    except:\n        pass\n"
    )
    t0 = time.perf_counter()
    result = sandbox._run(src, PHASES, wheels=False, limits=SandboxLimits(cpu_s=0.5, wall_s=4))
    elapsed = time.perf_counter() - t0
    assert_error(result, "timeout", "limit")
    assert elapsed < 4.5
    assert_still_works(sandbox)


def test_wall_clock_timeout(sandbox):
    src = STAND + "\nwhile True:\n    pass\n"
    t0 = time.perf_counter()
    result = sandbox._run(src, PHASES, wheels=False, limits=SandboxLimits(cpu_s=10, wall_s=1))
    assert time.perf_counter() - t0 < 2.5
    assert_error(result, "timeout", "wall-clock limit of 1 s")
    assert_still_works(sandbox)


@pytest.mark.parametrize(
    "snippet",
    ["x = np.ones(10**10)", "x = [0]\nwhile True:\n    x = x + x", "x = 'ab' * 10**10"],
)
def test_memory_limit(sandbox, snippet):
    limits = SandboxLimits(memory_bytes=256 << 20, cpu_s=5, wall_s=8)
    result = sandbox._run(STAND + "\n" + snippet + "\n", PHASES, wheels=False, limits=limits)
    assert_error(result, "memory", "memory limit of 256 MiB")
    assert result.error.line is not None and result.error.line > last_line(STAND)
    assert_still_works(sandbox)


def test_moderate_memory_is_fine(sandbox):
    # 80 MB inside a 256 MiB budget
    limits = SandboxLimits(memory_bytes=256 << 20)
    src = STAND + "\nBIG = np.ones(10**7)\n"
    assert sandbox._run(src, PHASES, wheels=False, limits=limits).ok


@pytest.mark.parametrize(
    ("body", "phrases"),
    [
        ("return (0.0, 0.3)", ("base_position", "(3,)", "(2,)")),
        ("return [[0.0, 0.0, 0.3]]", ("base_position", "(3,)", "(1, 3)")),
        ("return None", ("base_position", "NoneType")),
        ("return 'up'", ("base_position", "str")),
        ("return [0.0, [1.0], 2.0]", ("base_position", "not an array of numbers")),
        ("return (0.0, 0.0, 0.3j)", ("base_position", "real numbers")),
    ],
)
def test_bad_shape(sandbox, body, phrases):
    src = STAND.replace("return (0.0, 0.0, 0.3)", body)
    result = sandbox.run(src, PHASES)
    assert_error(
        result, "bad_shape", *phrases, line=src.splitlines().index("def base_position(phi):") + 1
    )
    assert result.error.function == "base_position"


def test_bad_shape_feet(sandbox):
    src = STAND.replace("[-0.19, -0.142, -0.28],\n", "")
    assert_error(sandbox.run(src, PHASES), "bad_shape", "foot_positions", "(4, 3)", "(3, 3)")
    assert_error(sandbox.run(JOINTS.replace("leg * 4", "leg * 3"), PHASES), "bad_shape", "(12,)")


@pytest.mark.parametrize(
    ("body", "phase"),
    [
        ("return (0.0, 0.0, math.inf if phi > 0.5 else 0.3)", "phi=0.5034"),
        ("return np.array([0.0, 0.0, 0.3]) / (phi - phi)", "phi=0"),
        ("return (0.0, 0.0, float('nan'))", "phi=0"),
    ],
)
def test_non_finite(sandbox, body, phase):
    src = STAND.replace("return (0.0, 0.0, 0.3)", body)
    result = sandbox.run(src, PHASES)
    line = src.splitlines().index("def base_position(phi):") + 1
    assert_error(result, "non_finite", "base_position", "nan or inf", phase, line=line)


# --------------------------------------------------------------------------- sandbox failures


def test_child_crash_is_reported(sandbox):
    result = sandbox._run(STAND, PHASES, wheels=False, limits=sandbox.limits, _fault="segv")
    assert_error(result, "sandbox", "crashed", "SIGSEGV")
    result = sandbox._run(STAND, PHASES, wheels=False, limits=sandbox.limits, _fault="exit")
    assert_error(result, "sandbox", "exited (code 3)")
    assert_still_works(sandbox)


def test_worker_death_is_recovered(sandbox):
    assert_still_works(sandbox)
    pid = sandbox._worker.proc.pid
    sandbox._worker.proc.kill()
    sandbox._worker.proc.wait()
    result = sandbox.run(STAND, PHASES)
    assert result.ok, result.error
    assert result.timings_ms["startup"] > 0.0
    assert sandbox._worker.proc.pid != pid


def _children_of(pid: int) -> list[int]:
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid and fields[0] != "Z":
                out.append(int(entry))
    return out


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    except OSError:
        return False


def test_worker_killed_mid_run(sandbox):
    assert_still_works(sandbox)
    worker = sandbox._worker
    box: list[SandboxResult] = []
    limits = SandboxLimits(cpu_s=10, wall_s=10)
    src = STAND + "\nwhile True:\n    pass\n"
    t = threading.Thread(
        target=lambda: box.append(sandbox._run(src, PHASES, wheels=False, limits=limits))
    )
    t.start()
    deadline = time.monotonic() + 5
    while not (children := _children_of(worker.proc.pid)) and time.monotonic() < deadline:
        time.sleep(0.01)
    assert children, "the program's process did not start"
    t0 = time.perf_counter()
    worker.proc.kill()
    t.join(timeout=10)
    assert time.perf_counter() - t0 < 2.0
    assert_error(box[0], "sandbox", "crashed")
    # the orphaned program process dies with its worker
    deadline = time.monotonic() + 2
    while any(_alive(c) for c in children) and time.monotonic() < deadline:
        time.sleep(0.01)
    assert not any(_alive(c) for c in children)
    assert_still_works(sandbox)


def test_bad_phases_do_not_raise(sandbox):
    assert_error(sandbox.run(STAND, np.zeros((2, 2))), "sandbox", "1-d")
    assert_error(sandbox.run(STAND, []), "sandbox", "non-empty")
    assert_error(sandbox.run(STAND, [0.0, float("nan")]), "sandbox", "finite")
    assert_error(sandbox.run(None, PHASES), "syntax", "source text")  # type: ignore[arg-type]


def _zombie_children(parents: set[int]) -> list[str]:
    zombies = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                stat = f.read()
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        if fields[0] == "Z" and int(fields[1]) in parents:
            zombies.append(stat.split(")")[0] + ")")
    return zombies


def test_no_zombies_left(sandbox):
    for src in (STAND, "x = (", STAND + "\nX = 1/0\n"):
        sandbox.run(src, PHASES)
    sandbox._run(STAND + "\nwhile True: pass\n", PHASES, wheels=False, limits=FAST)
    sandbox._run(STAND, PHASES, wheels=False, limits=FAST, _fault="segv")
    parents = {sandbox._worker.proc.pid, os.getpid()}
    # a finished child may be reaped just after its reply was sent: allow a moment
    deadline = time.monotonic() + 2.0
    while (zombies := _zombie_children(parents)) and time.monotonic() < deadline:
        time.sleep(0.01)
    assert not zombies


def test_static_check_accepts_good_programs():
    assert static_check(STAND) is None
    assert static_check(JOINTS) is None
    assert static_check(WHEELS) is None


# --------------------------------------------------------------------------- run_function

ARRAYS = {
    "pos": np.arange(12.0).reshape(4, 3),
    "contacts": np.array([[True, False], [False, True]]),
    "count": np.arange(5, dtype=np.int32),
}
FUNCS = """\
import math
import numpy as np


def check(ref):
    z = float(ref["pos"][:, 2].max())
    return z, z > 1.0, f"max z {z:.1f}"


def describe(ref):
    out = {}
    for name in ("pos", "contacts", "count"):
        a = ref[name]
        out[name] = [list(a.shape), str(a.dtype), bool(a.flags.writeable), a.tolist()]
    out["dt"] = ref["dt"]
    out["flag"] = ref["flag"]
    return out


def mutate(ref):
    ref["pos"][0, 0] = 1.0


def fails(ref):
    x = 0
    return 1 / x


def spins(ref):
    while True:
        pass


def returns_set(ref):
    return {1, 2}


def returns_nan(ref):
    return [1.0, math.nan]"""


def fn_line(name: str) -> int:
    return FUNCS.splitlines().index(f"def {name}(ref):") + 1


def assert_fn_error(result, kind: str, *phrases: str, line: int | None = None):
    assert isinstance(result, FunctionResult)
    assert not result.ok and result.value is None
    assert result.error is not None and result.error.kind == kind, result.error
    for phrase in phrases:
        assert phrase.lower() in result.error.message.lower(), result.error
    if line is not None:
        assert result.error.line == line, result.error


def test_run_function_returns_its_value(sandbox):
    result = sandbox.run_function(FUNCS, "check", ARRAYS)
    assert result.ok, result.error
    assert result.value == [11.0, True, "max z 11.0"]
    assert result.timings_ms["total"] > 0.0 and "call" in result.timings_ms
    # the module-level function uses the shared sandbox
    assert run_function(FUNCS, "check", ARRAYS).value == [11.0, True, "max z 11.0"]


def test_run_function_arrays_arrive_read_only(sandbox):
    result = sandbox.run_function(FUNCS, "describe", ARRAYS, scalars={"dt": 0.02, "flag": True})
    assert result.ok, result.error
    v = result.value
    assert v["pos"] == [[4, 3], "float64", False, ARRAYS["pos"].tolist()]
    assert v["contacts"] == [[2, 2], "bool", False, ARRAYS["contacts"].tolist()]
    assert v["count"] == [[5], "float64", False, [0.0, 1.0, 2.0, 3.0, 4.0]]
    assert v["dt"] == 0.02 and v["flag"] is True
    result = sandbox.run_function(FUNCS, "mutate", ARRAYS)
    assert_fn_error(result, "exception", "read-only", line=fn_line("mutate") + 1)
    assert ARRAYS["pos"][0, 0] == 0.0


def test_run_function_errors(sandbox):
    assert_fn_error(
        sandbox.run_function("import os\n\ndef f(ref):\n    return 1\n", "f", ARRAYS),
        "forbidden_import",
        "'os'",
        line=1,
    )
    reads_file = 'def reads_file(ref):\n    return open("/etc/passwd").read()\n'
    assert_fn_error(
        sandbox.run_function(reads_file, "reads_file", ARRAYS), "forbidden_call", "open()", line=2
    )
    assert_fn_error(
        sandbox.run_function(FUNCS, "fails", ARRAYS),
        "exception",
        "fails(ref) raised ZeroDivisionError",
        line=fn_line("fails") + 2,
    )
    result = sandbox.run_function(FUNCS, "returns_set", ARRAYS)
    assert_fn_error(result, "bad_shape", "returns_set(ref)", "set", line=fn_line("returns_set"))
    assert result.error.function == "returns_set"
    assert_fn_error(sandbox.run_function(FUNCS, "returns_nan", ARRAYS), "non_finite", "nan")
    assert_fn_error(sandbox.run_function(FUNCS, "missing", ARRAYS), "missing_function", "missing")
    assert_fn_error(sandbox.run_function(FUNCS, "check", {"x": np.array(["a"])}), "sandbox")
    assert_fn_error(sandbox.run_function(FUNCS, "_private", ARRAYS), "sandbox")


def test_run_function_timeouts(sandbox):
    t0 = time.perf_counter()
    result = sandbox._run_function(
        FUNCS, "spins", ARRAYS, scalars=None, limits=SandboxLimits(cpu_s=0.5, wall_s=4)
    )
    assert time.perf_counter() - t0 < 3.0
    assert_fn_error(result, "timeout", "CPU-time limit of 0.5 s", "spins(ref)")
    assert result.error.line in (fn_line("spins") + 1, fn_line("spins") + 2)
    result = sandbox._run_function(
        FUNCS, "spins", ARRAYS, scalars=None, limits=SandboxLimits(cpu_s=10, wall_s=1)
    )
    assert_fn_error(result, "timeout", "wall-clock limit of 1 s")
    assert sandbox.run_function(FUNCS, "check", ARRAYS).ok
    assert_still_works(sandbox)
