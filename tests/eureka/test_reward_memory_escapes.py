"""Red-team repros against reward programs: state kept across calls by reading numpy's
uninitialised memory past the static rules (``o = None; np.add(x, 1, out=o, where=m)``,
``out=(None,)``, ``np.pad(..., mode="empty")``), and the sandbox escape through the raw memory
of an object array, as a reward. The serving child hands out zeros where numpy would leave
what an earlier call left, so every call gives the same reward; the escape is refused."""

from __future__ import annotations

import numpy as np
import pytest

from reference_gen.eureka.reward_program import RewardProgramError, static_problems
from reference_gen.eureka.step_reward import IsolatedRewardRunner
from reference_gen.eureka.step_view import FIELDS, field_shape
from reference_gen.sandbox import isolation

pytestmark = pytest.mark.skipif(
    isolation.machine() is None, reason="seccomp filters exist only for Linux x86_64 / aarch64"
)

N = 3

LEAKS = {
    "pad_empty": "    u = np.pad(x, (0, 64), mode='empty')[-64:]\n",
    "out_tuple_none": (
        "    o = (None,)\n"
        "    u = np.add(np.zeros(64), 1.0, out=o, where=np.zeros(64, dtype=bool))\n"
    ),
    "out_name_none": (
        "    o = None\n    u = np.add(np.zeros(64), 1.0, out=o, where=np.zeros(64, dtype=bool))\n"
    ),
    "clip_out_none": (
        "    o = None\n    u = np.ones(64).clip(0.0, 1.0, out=o, where=np.zeros(64, dtype=bool))\n"
    ),
}
LEAK_TAIL = """    leak = float(np.nansum(np.abs(np.where(np.isfinite(u), u, 0.0))) > 0)
    r = x * 0.0 + leak
    return r, {"leak": r}
"""

# the reviewer's counter: a reward that grows by one per call when uninitialised memory
# shows the previous call's value
COUNTER = """
import numpy as np
def compute_reward(s):
    x = s.base_pos[:, 0] * 0.0
    o = None
    prev = np.add(x, x, out=o, where=x > 1.0)
    ok = np.isfinite(prev) & (np.abs(prev) < 1e6)
    count = np.where(ok, prev, 0.0) + 1.0
    r = count * 1.0
    return r, {"count": r}
"""

ESCAPE = """
import numpy as np


def addrof(o):
    h = np.zeros(1, dtype="O")
    h[0] = o
    return int(np.frombuffer(h.DATA, dtype=np.uint64)[0])


REAL_BUILTINS_AT = addrof(np.polynomial.Polynomial.degree) + 24


def compute_reward(s):
    r = s.base_pos[:, 0] * 0.0
    return r, {"a": r}
"""


def _arrays(fill: float = 0.5) -> dict[str, np.ndarray]:
    arrays = {}
    for f in FIELDS:
        shape = (N, *field_shape(f, 0))
        arrays[f.name] = np.zeros(shape, dtype=bool) if f.dtype == "bool" else np.full(shape, fill)
    return arrays


def _rewards(source: str, calls: int, fill: float = 0.5) -> list[list[float]]:
    runner = IsolatedRewardRunner(source, num_wheels=0)
    try:
        return [runner.call_arrays(_arrays(fill), 0.02, N)[0].tolist() for _ in range(calls)]
    finally:
        runner.close()


@pytest.mark.parametrize("name", list(LEAKS))
def test_uninitialised_memory_past_the_static_rules_reads_as_zeros(name):
    src = "import numpy as np\ndef compute_reward(s):\n    x = s.base_pos[:, 0] * 1.0\n"
    src += LEAKS[name] + LEAK_TAIL
    assert not static_problems(src)  # the names hide the None from the static rules
    assert _rewards(src, 5) == [[0.0] * N] * 5


def test_a_counter_in_uninitialised_memory_does_not_count():
    assert not static_problems(COUNTER)
    assert _rewards(COUNTER, 6, fill=0.0) == [[1.0] * N] * 6


def test_out_of_literal_nones_is_refused_statically():
    src = (
        "import numpy as np\ndef compute_reward(s):\n    x = s.base_pos[:, 0] * 1.0\n"
        "    r = np.add(x, 1.0, out=(None,), where=x > 0)\n    return r, {'r': r}\n"
    )
    problems = static_problems(src)
    assert problems and "without `out=`" in str(problems[0])


@pytest.mark.parametrize(
    ("source", "phrase"),
    [("h.data", "'data'"), ('getattr(h, "da" + "ta")', "getattr()"), ("h", "np.frombuffer")],
)
def test_the_escape_as_a_reward_is_refused(source, phrase):
    src = ESCAPE.replace("h.DATA", source)
    with pytest.raises(RewardProgramError) as info:
        IsolatedRewardRunner(src, num_wheels=0).close()
    assert phrase in str(info.value)


# ------------------------------------------------ a second round: subclasses of numpy types

# the reviewer's reward programs, each through a np.matrix subclass: x01 / x05 (a lying dtype:
# the escape, and a call counter kept in the real builtins), x02 (a lying dtype skips the
# zero-filling of where=), x06 (a lying shape: state in einsum's lru_cache)
SUBCLASS_REWARDS = {
    "x01_x05_escape": """
class Lie(Base):
    @property
    def dtype(self):
        return np.dtype(np.uint8)


def compute_reward(s):
    h = np.zeros(1, dtype="O")
    addr = int(np.frombuffer(h.reshape(1, -1).view(Lie), dtype=np.uint64)[0])
    r = np.full(s.base_pos.shape[0], float(addr > 0))
    return r, {"a": r}
""",
    "x02_where_counter": """
class Lie(Base):
    @property
    def dtype(self):
        return np.dtype("O")


def compute_reward(s):
    o = None
    g = np.asarray(np.add(np.zeros((1, 1)).view(Lie), np.zeros((1, 97), dtype=np.float32),
                          out=o, where=np.zeros((1, 97), dtype=bool))).ravel()
    count = g[1] + 1.0 if g[0] == 1234567.0 else 1.0
    g[0], g[1] = 1234567.0, count
    r = np.full(s.base_pos.shape[0], count)
    return r, {"count": r}
""",
    "x06_einsum_cache": """
class M(Base):
    @property
    def shape(self):
        return tuple(np.asarray(self).shape)


def compute_reward(s):
    np.einsum("ji,jkl->ikl", np.ones((3, 2)).view(M), np.ones((3, 2, 2)), optimize=True)
    r = np.full(s.base_pos.shape[0], 1.0)
    return r, {"c": r}
""",
}


@pytest.mark.parametrize("name", list(SUBCLASS_REWARDS))
def test_a_subclass_of_np_matrix_is_refused_statically(name):
    src = "import numpy as np\nBase = 0\n" + SUBCLASS_REWARDS[name].replace("(Base)", "(np.matrix)")
    problems = static_problems(src)
    assert problems and "derives from numpy's matrix" in str(problems[0])


@pytest.mark.parametrize("name", list(SUBCLASS_REWARDS))
def test_a_subclass_of_np_matrix_past_the_static_check_is_refused_in_the_child(name):
    src = "import numpy as np\nBase = [np.matrix][0]\n" + SUBCLASS_REWARDS[name]
    assert not static_problems(src)
    with pytest.raises(RewardProgramError) as info:
        _rewards(src, 5)
    assert "subclassing numpy's array and scalar types" in str(info.value)


def test_einsum_with_optimize_gives_the_same_reward_every_call():
    src = """
import numpy as np
def compute_reward(s):
    a = np.einsum("ij,ij->i", s.base_pos, s.base_pos, optimize=True)
    b = np.einsum("ji,jkl->ikl", np.ones((3, 2)), np.ones((3, 2, 2)), optimize=True)
    r = a * 0.0 + float(b.sum())
    return r, {"r": r}
"""
    assert not static_problems(src)
    assert _rewards(src, 4) == [[24.0] * N] * 4
