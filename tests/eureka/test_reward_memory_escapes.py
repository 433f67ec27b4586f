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
