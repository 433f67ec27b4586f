"""The long-lived isolated child for batched functions (future Eureka reward programs)."""

from __future__ import annotations

import os
import time

import numpy as np
import pytest

from reference_gen.sandbox import SandboxLimits, isolation
from reference_gen.sandbox.isolated_function import IsolatedFunction, IsolatedFunctionError

pytestmark = pytest.mark.skipif(
    isolation.machine() is None, reason="seccomp filters exist only for Linux x86_64 / aarch64"
)

REWARD = """\
import numpy as np

def reward(ref):
    q, q_ref = ref["joint_pos"], ref["ref_joint_pos"]
    return np.exp(-2.0 * np.sum((q - q_ref) ** 2, axis=-1))

def terms(ref):
    d = ref["joint_pos"] - ref["ref_joint_pos"]
    return {"pose": np.sum(d ** 2, axis=-1), "alive": np.ones(len(d))}

def fails(ref):
    return ref["joint_pos"][0, 99]

def spins(ref):
    while True:
        pass

def writes(ref):
    ref["joint_pos"][0, 0] = 1.0

def strings(ref):
    return "high"
"""


def arrays(n: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(n)
    return {"joint_pos": rng.normal(size=(n, 12)), "ref_joint_pos": rng.normal(size=(n, 12))}


@pytest.fixture()
def served():
    with IsolatedFunction(SandboxLimits(cpu_s=0.5, wall_s=3.0)) as f:
        yield f


@pytest.mark.parametrize("n", [1, 64])
def test_batched_reward_matches_numpy(served, n):
    served.start(REWARD, "reward")
    if not served.isolation["seccomp"]:
        pytest.skip(f"seccomp unavailable: {served.isolation['problems']}")
    for _ in range(3):  # many calls, one child
        a = arrays(n)
        r = served(a)
        expected = np.exp(-2.0 * np.sum((a["joint_pos"] - a["ref_joint_pos"]) ** 2, axis=-1))
        assert r.dtype == np.float64 and r.shape == (n,)
        np.testing.assert_allclose(r, expected)


def test_dict_results(served):
    served.start(REWARD, "terms")
    out = served(arrays(4))
    assert set(out) == {"pose", "alive"} and out["alive"].tolist() == [1.0] * 4


def test_call_errors_keep_the_child(served):
    served.start(REWARD, "fails")
    with pytest.raises(IsolatedFunctionError, match="IndexError"):
        served(arrays(2))
    with pytest.raises(IsolatedFunctionError, match="IndexError"):
        served(arrays(2))  # still serving
    served.start(REWARD, "writes")
    with pytest.raises(IsolatedFunctionError, match="read-only"):
        served(arrays(2))
    served.start(REWARD, "strings")
    with pytest.raises(IsolatedFunctionError, match="not an array of numbers"):
        served(arrays(2))


def test_cpu_limit_per_call(served):
    served.start(REWARD, "spins")
    t0 = time.perf_counter()
    with pytest.raises(IsolatedFunctionError) as info:
        served(arrays(1))
    assert info.value.error.kind == "timeout" and time.perf_counter() - t0 < 3.5


def test_start_refuses_bad_programs(served):
    with pytest.raises(IsolatedFunctionError, match="'os'"):
        served.start("import os\ndef f(ref):\n    return 0\n", "f")
    with pytest.raises(IsolatedFunctionError, match="does not define"):
        served.start(REWARD, "missing")
    with pytest.raises(IsolatedFunctionError, match="start"):
        served(arrays(1))


def test_the_child_is_gone_after_close():
    f = IsolatedFunction()
    f.start(REWARD, "reward")
    pid = f._worker.proc.pid
    f.close()
    deadline = time.monotonic() + 3
    while os.path.exists(f"/proc/{pid}") and time.monotonic() < deadline:
        time.sleep(0.01)
    assert not os.path.exists(f"/proc/{pid}")
