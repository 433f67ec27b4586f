"""Reward-program calls whose result depends on what an earlier call left in memory, or that
change state every call shares, are refused before the program runs."""

import pytest

from reference_gen.eureka import validate_reward_program

HEAD = "import numpy as np\n\n\ndef compute_reward(s):\n    n = s.base_pos.shape[0]\n"
TAIL = "    return r, {'r': r}\n"


@pytest.mark.parametrize(
    ("body", "needle"),
    [
        ("    r = np.ndarray((n,))\n", "`ndarray(...)` returns uninitialised memory"),
        ("    r = np.recarray((n,), dtype=[('x', float)]).x\n", "`recarray(...)`"),
        ("    v = s.base_pos[:, 0]\n    r = np.divide(v, v - 1.0, where=v > 2.0)\n",
         "without `out=`"),
        ("    np.polynomial.set_default_printstyle('ascii')\n    r = np.zeros(n)\n",
         "set_default_printstyle"),
    ],
)  # fmt: skip
def test_refused_with_the_fix(body, needle):
    problems = validate_reward_program(HEAD + body + TAIL, "go2")
    assert problems and needle in problems[0].message


@pytest.mark.parametrize(
    "body",
    [
        "    v = s.base_pos[:, 0]\n    r = np.divide(v, v - 1.0, out=np.zeros_like(v), where=v > 2.0)\n",
        "    m = s.base_pos > 0\n    r = np.sum(s.base_pos, axis=1, where=m)\n",
        "    r = np.where(s.base_pos[:, 0] > 0, 1.0, 0.0)\n",
        "    r = np.zeros(n) + float(isinstance(s.base_pos, np.ndarray))\n",
    ],
)
def test_the_defined_forms_pass(body):
    assert validate_reward_program(HEAD + body + TAIL, "go2") == []
