"""The reward program's isolated child: no state between calls (not in the namespace, not on
what the namespaces share, not in numpy's generator), one namespace in memory at a time, a top
level cheap enough to run before every call, its CPU time accounted, errors that name the field
or the file, and no imitation-reward settings in the Eureka envs."""

from __future__ import annotations

import os
import resource
import signal
import time

import gymnasium as gym
import numpy as np
import pytest

import mimic_envs  # noqa: F401  (registers the ids)
from mimic_envs.robots import load as load_robot
from reference_gen.eureka import SandboxRewardRunner, validate_reward_program
from reference_gen.eureka.human_rewards import human_reward, human_reward_skills
from reference_gen.eureka.registered import REWARD_FILE, register_reward, registered_reward
from reference_gen.eureka.reward_program import RewardProgramError
from reference_gen.eureka.step_reward import IsolatedRewardRunner
from reference_gen.eureka.step_view import sample_view
from reference_gen.sandbox import SandboxLimits, framing, isolation, jobs, restricted, serving
from reference_gen.sandbox.inputs import pack_function_inputs
from reference_gen.sandbox.isolated_function import (
    MAX_TOP_LEVEL_S,
    IsolatedFunction,
    IsolatedFunctionError,
)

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


def _served(source: str, limits: SandboxLimits | None = None, **kwargs) -> IsolatedFunction:
    fn = IsolatedFunction(limits or SandboxLimits(cpu_s=2.0, wall_s=10.0), **kwargs)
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


# ------------------------------------------------- what every namespace shares keeps nothing

SHARED_CHANGES = {
    "np.counter = [0]": "module 'numpy'",
    "math.c = 1": "module 'math'",
    "np.linalg.c = 1": "module 'numpy.linalg'",
    "np.random.c = 1": "module 'numpy.random'",
    "del np.pi": "module 'numpy'",
    "np.sin.c = 1": "ufunc 'sin'",
    "np.sum.c = 1": "function 'sum'",
    "np.linalg.norm.c = 1": "function 'norm'",
    "np.finfo(np.float64).c = 1": "a finfo object",
    "np.polynomial.Polynomial.c = 1": "class 'Polynomial'",
    "print.c = 1": "the builtin print",
    "getattr.c = 1": "the builtin getattr",
    "hasattr.c = 1": "the builtin hasattr",
}


@pytest.mark.parametrize("statement", sorted(SHARED_CHANGES))
def test_what_the_namespaces_share_refuses_attributes(statement):
    source = (
        "import math\nimport numpy as np\n\n\ndef f(ref):\n    if ref['x'][0] == 0.0:\n"
        f"        {statement}\n    return ref['x']\n"
    )
    fn = _served(source)
    try:
        with pytest.raises(IsolatedFunctionError) as err:
            fn({"x": np.zeros(2)})
        np.testing.assert_array_equal(fn({"x": np.ones(2)}), np.ones(2))  # still serving
    finally:
        fn.close()
    assert err.value.error.kind == "forbidden_call" and err.value.error.line == 7
    message = str(err.value)
    assert f"of {SHARED_CHANGES[statement]}" in message
    assert "is shared by every call, and a program keeps no state between calls" in message


def test_the_shared_counter_of_the_review_is_refused_in_the_env():
    counting = (
        "import numpy as np\n\n\ndef compute_reward(s):\n"
        "    if not hasattr(np, 'calls'):\n        np.calls = [0]\n"
        "    np.calls[0] += 1\n    r = np.full(s.base_pos.shape[0], float(np.calls[0]))\n"
        "    return r, {'calls': r}\n"
    )
    (problem,) = validate_reward_program(counting, "go2")
    assert problem.kind == "forbidden_construct" and problem.line == 6
    assert "changing attribute 'calls' of module 'numpy' is not allowed" in problem.message
    with pytest.raises(RewardProgramError, match="changing attribute 'calls'"):
        gym.make("EurekaGo2-Trot-v0", reward=counting)


@pytest.fixture(scope="module")
def environment():
    """The worker's restricted environment, built here (numpy's global generator restored)."""
    state = np.random.get_state()
    yield restricted.Environment()
    np.random.set_state(state)


def test_the_restricted_builtins_take_no_attributes(environment):
    for name in ("print", "getattr", "hasattr", "__build_class__", restricted.ATTRIBUTE_GUARD):
        builtin = environment.builtins[name]
        assert not hasattr(builtin, "__dict__"), name
        with pytest.raises(AttributeError):
            builtin.c = 1
    with pytest.raises(AttributeError):  # a bound method: no attributes of its own either
        environment.builtins["__import__"].c = 1


def test_numpys_mutable_tables_are_read_only_copies(environment):
    np_proxy = environment.numpy_proxy
    with pytest.raises(TypeError):
        np_proxy.typecodes["c"] = "d"
    assert np_proxy.typecodes["Float"] == np.typecodes["Float"]
    for domain in (np_proxy.polynomial.Polynomial.domain, np_proxy.polynomial.polynomial.polyx):
        with pytest.raises(ValueError):
            domain.setflags(write=True)  # not even made writable again
    assert np_proxy.empty is np.zeros and np_proxy.empty_like is np.zeros_like


OWN_OBJECTS = """\
import numpy as np


class Counter:
    total = 0


def helper():
    return 1


def f(ref):
    c = Counter()
    c.seen = 1
    c.seen += 1
    Counter.total += 1
    helper.calls = getattr(helper, "calls", 0) + 1
    a = np.zeros(6)
    a.shape = (2, 3)
    del c.seen
    return np.full(2, float(Counter.total + helper.calls + a.shape[0]))
"""


def test_a_program_changes_its_own_objects_and_each_call_starts_over():
    fn = _served(OWN_OBJECTS)
    try:
        values = [fn({"x": np.zeros(2)}).tolist() for _ in range(3)]
    finally:
        fn.close()
    assert values == [[4.0, 4.0]] * 3


def test_numpy_settings_and_uninitialised_memory_do_not_carry_over():
    source = """\
import numpy as np


def f(ref):
    before = np.geterr()["divide"] == "raise"
    np.seterr(all="raise")
    junk = np.full(64, 7.0)
    del junk
    fresh = np.empty(64)
    return np.array([float(before), float(np.abs(fresh).sum())])
"""
    fn = _served(source)
    try:
        values = [fn({"x": np.zeros(2)}).tolist() for _ in range(3)]
    finally:
        fn.close()
    assert values == [[0.0, 0.0]] * 3


# ----------------------------------------------------------------- numpy's global generator

RANDOM = """\
import numpy as np

W = np.random.uniform(0.5, 1.0)


def f(ref):
    return np.array([W, np.random.rand()])
"""


def test_the_global_generator_gives_the_same_values_every_call_and_in_every_child():
    runs = []
    for _ in range(2):
        fn = _served(RANDOM)
        try:
            runs.append([fn({"x": np.zeros(1)}).tolist() for _ in range(4)])
        finally:
            fn.close()
    assert runs[0] == runs[1] == [runs[0][0]] * 4
    w, r = runs[0][0]
    assert 0.5 <= w <= 1.0 and 0.0 <= r < 1.0


@pytest.mark.parametrize("call", ["get_bit_generator()", "set_bit_generator(None)"])
def test_the_global_bit_generator_is_out_of_reach(call):
    with pytest.raises(IsolatedFunctionError, match=f"numpy.random.{call.split('(')[0]}"):
        _served(f"import numpy as np\n\n\ndef f(ref):\n    return np.random.{call}\n")


def test_reward_programs_may_not_draw_random_numbers():
    source = (
        "import numpy as np\n\n\ndef compute_reward(s):\n"
        "    r = np.random.rand(s.base_pos.shape[0])\n    return r, {'noise': r}\n"
    )
    (problem,) = validate_reward_program(source, "go2")
    assert problem.kind == "forbidden_construct" and problem.line == 5
    assert "`np.random` is not available in a reward program" in problem.message
    assert "deterministic function of the step view" in problem.message


# ------------------------------------------------------------------------------ memory

TABLE = """\
import numpy as np

{top}


def f(ref):
    return np.full(2, float(TABLE.size))
"""


@pytest.mark.parametrize(
    "top",
    [
        "TABLE = np.ones(20_000_000)",  # 160 MB: two namespaces' tables would not fit
        "class Tables:\n    ONE = np.ones(20_000_000)\n\n\nTABLE = Tables.ONE",
        "CYCLE = [np.ones(20_000_000)]\nCYCLE.append(CYCLE)\nTABLE = CYCLE[0]",
    ],
    ids=["module", "class", "cycle"],
)
def test_one_namespace_at_a_time_fits_a_large_table(top):
    limits = SandboxLimits(cpu_s=5.0, wall_s=30.0, memory_bytes=256 << 20)
    fn = _served(TABLE.format(top=top), limits, max_top_level_s=5.0)
    try:
        values = [fn({"x": np.zeros(2)})[0] for _ in range(4)]
    finally:
        fn.close()
    assert values == [20_000_000.0] * 4


def test_an_error_of_the_rerun_top_level_is_named_as_the_top_levels(environment):
    raw = {
        "kind": "serve",
        "function": "f",
        "source": "X = 1\n\n\ndef f(ref):\n    return X\n",
        # generous: the profiling timer counts the CPU time of every thread of this test process
        "limits": {"cpu_s": 30.0, "wall_s": 60.0, "memory_bytes": 1 << 30},
    }
    job = jobs.Job(raw, environment)
    handler = signal.getsignal(signal.SIGPROF)
    try:
        jobs.load(job)
        restricted.disarm()
        job.function, job.call, job.loaded = "f", "f(ref)", True
        job.code = restricted.compile_program("X = [][1]\n", guard_attributes=True)
        failed = serving._fresh_namespace(job)
    finally:
        restricted.disarm()
        restricted.sealed = False
        signal.signal(signal.SIGPROF, handler)
    assert isinstance(failed, jobs.Failed)
    message = failed.error["message"]
    assert message.startswith("the program raised IndexError: list index out of range while its ")
    assert "top level ran again for a call (in the program's top-level code at line 1" in message
    assert "f(ref)" not in message
    assert job.call == "f(ref)"  # the next call is named again


# ------------------------------------------------------------------- the top level's cost

HEAVY_TOP = """\
import numpy as np

TABLE = np.zeros(1)
for i in range(20_000):
    TABLE = TABLE + np.sin(np.arange(1000.0))[:1]


def f(ref):
    return np.full(2, float(TABLE[0]))
"""


def test_a_top_level_too_costly_to_run_before_every_call_is_refused():
    with pytest.raises(IsolatedFunctionError) as err:
        _served(HEAVY_TOP)
    assert err.value.error.kind == "timeout"
    message = str(err.value)
    assert len(message.splitlines()) == 1
    assert "the program's top level takes " in message
    limit = f"more than the {MAX_TOP_LEVEL_S * 1e3:g} ms allowed"
    assert f"ms of CPU and runs before every call (each call gets a fresh namespace), {limit}" in (
        message
    )
    assert message.endswith("compute the rest inside f(ref)")
    fn = _served(HEAVY_TOP, max_top_level_s=30.0)  # a caller may allow more
    fn.close()


def test_a_reward_whose_top_level_is_too_costly_is_refused_by_validation_and_the_env():
    reward = HEAVY_TOP.replace("def f(ref):\n    return np.full(2, float(TABLE[0]))\n", "") + (
        "def compute_reward(s):\n    r = s.base_pos[:, 0] * TABLE[0]\n    return r, {'r': r}\n"
    )
    (problem,) = validate_reward_program(reward, "go2")
    assert problem.kind == "timeout" and "runs before every call" in problem.message
    assert problem.message.endswith("compute the rest inside compute_reward(s)")
    with pytest.raises(RewardProgramError) as err:
        IsolatedRewardRunner(reward, 0)
    assert err.value.kind == "timeout"
    assert err.value.message.endswith("compute the rest inside compute_reward(s)")


def test_the_hand_written_rewards_top_levels_are_far_below_the_bound():
    for robot in ("go2", "go2w"):
        spec = load_robot(robot)
        for skill in human_reward_skills(robot):
            runner = SandboxRewardRunner(human_reward(robot, skill))
            runner(sample_view(spec, 2))
            assert runner.top_level_ms is not None
            assert runner.top_level_ms < MAX_TOP_LEVEL_S * 1e3 / 10, (robot, skill)


def test_close_does_not_hang_while_the_child_is_busy():
    source = (
        "import numpy as np\n\n\ndef f(ref):\n    a = np.ones((300, 300))\n"
        "    for _ in range(10_000):\n        a = a @ a / 300.0\n    return ref['x']\n"
    )
    fn = _served(source, SandboxLimits(cpu_s=30.0, wall_s=60.0))
    specs, data, _ = pack_function_inputs("f", {"x": np.zeros(2)}, None)
    fn._worker.send(framing.with_arrays({"arrays": specs}, data), time.monotonic() + 5.0)
    t0 = time.monotonic()
    fn.close()  # the call in flight runs for ~30 s
    assert time.monotonic() - t0 < 3.0
    assert fn.function is None
