"""The reward program's isolated child: no state between calls, its CPU time accounted, errors
that name the field or the file, and no imitation-reward settings in the Eureka envs."""

from __future__ import annotations

import os
import resource

import gymnasium as gym
import numpy as np
import pytest

import mimic_envs  # noqa: F401  (registers the ids)
from reference_gen.eureka import validate_reward_program
from reference_gen.eureka.registered import REWARD_FILE, register_reward, registered_reward
from reference_gen.eureka.reward_program import RewardProgramError
from reference_gen.sandbox import SandboxLimits, isolation
from reference_gen.sandbox.isolated_function import IsolatedFunction

pytestmark = pytest.mark.skipif(
    isolation.machine() is None, reason="seccomp filters exist only for Linux x86_64 / aarch64"
)

COUNTING = """\
import numpy as np

COUNT = []
TOTALS = {"n": 0}


def compute_reward(s, seen=[]):
    COUNT.append(1)
    seen.append(1)
    TOTALS["n"] += 1
    r = np.full(s.base_pos.shape[0], float(len(COUNT) + len(seen) + TOTALS["n"]))
    return r, {"calls": r}
"""

FUNCTION_STATE = """\
import numpy as np

CALLS = []


def f(ref, cache={}):
    CALLS.append(1)
    cache[len(cache)] = 1
    return {"calls": np.full(len(ref["x"]), float(len(CALLS) + len(cache)))}
"""

BURN = """\
import numpy as np


def f(ref):
    a = np.ones((200, 200))
    for _ in range(30):
        a = a @ a / 200.0
    return {"r": ref["x"] + 0.0 * a[0, 0]}
"""


def _served(source: str) -> IsolatedFunction:
    fn = IsolatedFunction(SandboxLimits(cpu_s=2.0, wall_s=10.0))
    fn.start(source, "f")
    if not fn.isolation["seccomp"]:
        fn.close()
        pytest.skip(f"seccomp unavailable: {fn.isolation['problems']}")
    return fn


def test_module_state_does_not_survive_between_calls():
    fn = _served(FUNCTION_STATE)
    try:
        values = [fn({"x": np.zeros(3)})["calls"].tolist() for _ in range(4)]
    finally:
        fn.close()
    assert values == [[2.0, 2.0, 2.0]] * 4  # one append to each, every call


def test_an_env_gives_the_same_rewards_for_the_same_seed_and_actions():
    assert validate_reward_program(COUNTING, "go2") == []
    env = gym.make("EurekaGo2-Trot-v0", reward=COUNTING)
    try:
        episodes = []
        for _ in range(2):
            env.reset(seed=0)
            episodes.append([env.step(np.zeros(12))[1] for _ in range(3)])
    finally:
        env.close()
    assert episodes[0] == episodes[1] == [3.0, 3.0, 3.0]


def _children_of(pid: int) -> list[int]:
    kids = []
    for task in os.listdir(f"/proc/{pid}/task"):
        with open(f"/proc/{pid}/task/{task}/children") as f:
            kids += [int(c) for c in f.read().split()]
    return kids


def _cpu_s(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _descendants_cpu_s(pid: int) -> dict[int, float] | None:
    """CPU seconds of each live descendant of ``pid`` (None where /proc lacks children)."""
    try:
        stack = _children_of(pid)
    except OSError:
        return None
    out = {}
    while stack:
        child = stack.pop()
        out[child] = _cpu_s(child)
        stack += _children_of(child)
    return out


def _children_cpu_s() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def test_the_served_childs_cpu_time_reaches_rusage_children_on_close():
    earlier = _descendants_cpu_s(os.getpid())  # e.g. a shared sandbox worker, still running
    if earlier is None:
        pytest.skip("/proc/<pid>/task/<tid>/children is not available")
    fn = _served(BURN)
    try:
        for _ in range(6):
            fn({"x": np.zeros(2)})
        now = _descendants_cpu_s(os.getpid()) or {}
        used = sum(cpu for pid, cpu in now.items() if pid not in earlier)  # worker and child
        before = _children_cpu_s()
    finally:
        fn.close()
    assert used > 0.05
    assert _children_cpu_s() - before >= 0.8 * used


def test_an_unknown_field_names_the_closest_and_lists_the_fields():
    source = (
        "import numpy as np\n\n\ndef compute_reward(s):\n"
        "    r = s.foot_contacts[:, 0] * 1.0\n    return r, {'c': r}\n"
    )
    (problem,) = validate_reward_program(source, "go2")
    assert problem.kind == "runtime" and problem.line == 5
    assert "the step view s has no field 'foot_contacts'; did you mean s.contacts?" in str(problem)
    assert "its fields: base_pos, base_quat" in problem.message and "phase, dt)" in problem.message
    assert "EurekaStepRecord" not in problem.message


def test_a_broken_registered_program_names_its_file():
    path = register_reward(
        "go2", "Trot", "def compute_reward(s):\n    raise ValueError('boom')\n", {"origin": "t"}
    )
    assert registered_reward("go2", "Trot") == path and path.name == REWARD_FILE
    with pytest.raises(RewardProgramError) as err:
        gym.make("EurekaGo2-Trot-v0")
    assert "boom" in str(err.value)
    assert f"in the reward program registered at {path}: fix or delete that file" in str(err.value)


def test_a_reward_file_names_itself(tmp_path):
    bad = tmp_path / "bad_reward.py"
    bad.write_text("def compute_reward(s):\n    return 1\n")
    with pytest.raises(RewardProgramError) as err:
        gym.make("EurekaGo2-Trot-v0", reward=str(bad))
    assert str(err.value).endswith(f"(in {bad})")


@pytest.mark.parametrize(
    "kwargs, named",
    [
        ({"reward__joint_pos_weight": 2.0}, "reward__joint_pos_weight"),
        ({"config": {"reward": {"joint_pos_weight": 1.0}}}, "config['reward']"),
    ],
)
def test_imitation_reward_settings_are_refused(kwargs, named):
    with pytest.raises(ValueError) as err:
        gym.make("EurekaGo2-Trot-v0", **kwargs)
    message = str(err.value)
    assert message.startswith(f"{named}: the Eureka envs' reward is the reward program")
    assert len(message.splitlines()) == 1
