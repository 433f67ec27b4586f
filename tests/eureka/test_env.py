"""The Eureka{Robot}-{Skill}-v0 envs: reward programs per step, errors, ids, vector equivalence."""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np
import pytest

import mimic_envs  # noqa: F401  (registers the ids)
from mimic_envs import references
from mimic_envs.envs.registration import registered_eureka_ids
from reference_gen.eureka.env import EurekaEnv, EurekaVecEnv
from reference_gen.eureka.reward_program import RewardProgramError
from reference_gen.eureka.step_view import sample_view
from reference_gen.sandbox import isolation
from tests.eureka.test_reward_programs import FORBIDDEN, VALID, _attempt

pytestmark = pytest.mark.skipif(
    isolation.machine() is None, reason="seccomp filters exist only for Linux x86_64 / aarch64"
)

EXPECTED_IDS = sorted(
    "Eureka" + e.env_id.removeprefix("Mimic")
    for e in references.list_references(include_invalid=False)
    if e.source == "builtin"
)


def _in_process(source: str, view) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The test's own (trusted) evaluation of a program, to compare the env with."""
    namespace: dict = {}
    exec(compile(source, "<test>", "exec"), namespace)  # test code, not an LLM's
    return namespace["compute_reward"](view)


def test_every_builtin_skill_has_an_id_that_makes_resets_and_steps():
    assert len(EXPECTED_IDS) == 12 and set(EXPECTED_IDS) <= set(registered_eureka_ids())
    for env_id in EXPECTED_IDS:
        env = gym.make(env_id)
        try:
            assert env.unwrapped.reward_origin == "hand-written"
            obs, _ = env.reset(seed=0)
            assert env.observation_space.contains(obs)
            for _ in range(3):
                obs, reward, _, _, info = env.step(env.action_space.sample())
            terms = info["reward_terms"]
            assert list(terms) == env.unwrapped.reward_components
            assert all(isinstance(v, float) for v in terms.values())
            assert sum(terms.values()) == pytest.approx(reward, abs=1e-6), env_id
        finally:
            env.close()


def test_valid_program_terms_are_its_components_and_sum_to_the_reward():
    env = gym.make("EurekaGo2W-Trot-v0", reward=VALID, randomize=True)
    env.reset(seed=3)
    for _ in range(4):
        _, reward, _, _, info = env.step(env.action_space.sample())
        expected_reward, expected = _in_process(VALID, env.unwrapped.step_view())
        assert set(info["reward_terms"]) == {"speed", "upright"}
        for k, v in expected.items():
            assert info["reward_terms"][k] == pytest.approx(float(v[0]), rel=1e-12, abs=1e-15)
        assert reward == pytest.approx(float(expected_reward[0]), rel=1e-12)
        assert sum(info["reward_terms"].values()) == pytest.approx(reward, abs=1e-9)
    assert env.unwrapped.reward_origin == "given"
    env.close()


def test_vector_env_terms_are_arrays_and_one_round_trip_per_step():
    env = gym.make_vec(
        "EurekaGo2-Trot-v0", num_envs=16, vectorization_mode="vector_entry_point", reward=VALID
    )
    env.reset(seed=0)
    runner = env.unwrapped.core.runner
    before = runner.calls
    for _ in range(5):
        _, reward, _, _, info = env.step(env.action_space.sample())
        assert reward.shape == (16,)
        assert {k: v.shape for k, v in info["reward_terms"].items()} == {
            "speed": (16,),
            "upright": (16,),
        }
        np.testing.assert_allclose(sum(info["reward_terms"].values()), reward, atol=1e-9)
    assert runner.calls - before == 5
    env.close()


def _raises_at_step_10(body: str) -> str:
    return VALID.replace("    return", body + "\n    return")


# from step 10 on; never on the dry run's sample views (their actions are not zero)
LATE = "(s.time > 9.5 * s.dt) & (s.action[:, 0] == 0.0)"
RAISE_10 = f"    if np.any({LATE}):\n        raise ValueError('boom')"
NAN_10 = f"    speed = speed * np.where({LATE}, np.nan, 1.0)"


@pytest.mark.parametrize(
    "body, kind, text, line",
    [
        (RAISE_10, "runtime", "compute_reward(s) raised ValueError: boom", 8),
        (NAN_10, "non_finite", "guard divisions", None),
    ],
    ids=["raise", "nan"],
)
@pytest.mark.parametrize("vector", [False, True], ids=["single", "vector"])
def test_program_failing_at_step_10_is_a_structured_error(body, kind, text, line, vector):
    source = _raises_at_step_10(body)
    if vector:
        env = gym.make_vec(
            "EurekaGo2-Trot-v0", num_envs=3, vectorization_mode="vector_entry_point", reward=source
        )
    else:
        env = gym.make("EurekaGo2-Trot-v0", reward=source)
    env.reset(seed=0)
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    for _ in range(9):
        env.step(zero)
    with pytest.raises(RewardProgramError) as info:
        env.step(zero)
    err = info.value
    assert (err.kind, err.step) == (kind, 10)
    assert text in err.message and "step 10" in str(err)
    if line is not None:
        assert err.line == line
    env.close()


@pytest.mark.parametrize("body, named, kind", FORBIDDEN, ids=[f[1][:30] for f in FORBIDDEN])
def test_forbidden_construct_refused_at_make_and_never_runs(body, named, kind, tmp_path):
    marker = tmp_path / "marker"
    source = _attempt(body, str(marker))
    with pytest.raises(RewardProgramError) as info:
        gym.make("EurekaGo2-Trot-v0", reward=source)
    assert info.value.kind == kind and named in info.value.message
    assert not marker.exists()


def test_bad_programs_are_refused_at_make_with_feedback():
    cases = [
        ("return s.joint_pos, {'a': s.joint_pos}", "shape", "expected (N,) = (4,)"),
        ("return 1.0, {'a': 1.0}", "shape", "single number"),
        ("return s.time", "shape", "must return a pair"),
        ("return s.time, {'a': s.time * 2.0}", "sum_mismatch", "components sum to"),
        ("s.base_pos[:, 0] = 0.0\n    return s.time, {'a': s.time}", "runtime", "read-only"),
        ("r = np.squeeze(s.time)\n    return r, {'a': r}", "shape", "N = 1 robot"),
    ]
    for ret, kind, text in cases:
        source = f"import numpy as np\n\n\ndef compute_reward(s):\n    {ret}\n"
        with pytest.raises(RewardProgramError) as info:
            EurekaEnv("go2", "Trot", reward=source)
        assert info.value.kind == kind and text in info.value.message, (ret, info.value)


def test_reward_from_a_file_and_the_registered_program(tmp_path):
    from reference_gen.eureka.registered import register_reward

    path = tmp_path / "my_reward.py"
    path.write_text(VALID)
    env = gym.make("EurekaGo2-Bound-v0", reward=str(path))
    assert env.unwrapped.reward_origin == f"file {path}"
    env.close()
    register_reward("go2", "Bound", VALID, {"fitness": 1.0})
    env = gym.make("EurekaGo2-Bound-v0")
    assert env.unwrapped.reward_origin.startswith("registered ")
    assert env.unwrapped.reward_components == ["speed", "upright"]
    env.close()
    with pytest.raises(ValueError, match="cannot read the reward program"):
        gym.make("EurekaGo2-Bound-v0", reward=str(tmp_path / "missing.py"))


def test_observation_has_no_reference_channels_and_the_command_where_there_is_one():
    trot = EurekaEnv("go2", "Trot", obs_mode="dict")
    flip = EurekaEnv("go2w", "FrontFlip")
    for env in (trot, flip):
        names = set(env.obs_layout) if env is flip else set(env.obs_layout["teacher"])
        assert not [n for n in names if n.startswith("goal/") or "lookahead" in n]
        assert {"task/phase", "task/time"} <= names
    assert "task/command" in trot.obs_layout["student"]
    np.testing.assert_allclose(trot.command, [0.6, 0.0, 0.0], atol=0.02)
    assert flip.command is None and "task/command" not in flip.obs_layout
    obs, _ = trot.reset(seed=0)
    sl = trot.obs_layout["teacher"]["task/command"]
    np.testing.assert_allclose(obs["teacher"][sl], trot.command, rtol=1e-6)
    obs, _, _, _, _ = trot.step(trot.action_space.sample())
    np.testing.assert_allclose(obs["teacher"][trot.obs_layout["teacher"]["task/time"]], [0.02])
    trot.close()
    flip.close()


def test_no_termination_on_deviation_from_the_reference():
    env = EurekaEnv("go2w", "Trot")
    assert env.config.termination.max_root_pos_error is None
    assert env.config.termination.max_root_rot_error is None
    env.close()
    with pytest.raises(ValueError, match="feed-forward"):
        EurekaEnv("go2w", "Trot", control__reference_feedforward=True)


def test_vector_robot_i_equals_the_single_env():
    n, steps = 3, 6
    venv = EurekaVecEnv("go2w", "Trot", num_envs=n, randomize=True)
    vobs, _ = venv.reset(seed=11)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.3, 0.3, (steps, n, 16)).astype(np.float32)
    out = [venv.step(a) for a in actions]
    for i in range(n):
        env = EurekaEnv("go2w", "Trot", randomize=True)
        obs, _ = env.reset(seed=11 + i)
        np.testing.assert_allclose(obs, vobs[i], rtol=1e-6, atol=1e-6)
        for t in range(steps):
            obs, reward, terminated, truncated, info = env.step(actions[t, i])
            vo, vr, vterm, vtrunc, vinfo = out[t]
            np.testing.assert_allclose(obs, vo[i], rtol=1e-6, atol=1e-6)
            assert reward == pytest.approx(vr[i], rel=1e-9, abs=1e-12)
            assert (terminated, truncated) == (vterm[i], vtrunc[i])
            for k, v in info["reward_terms"].items():
                assert v == pytest.approx(vinfo["reward_terms"][k][i], rel=1e-9, abs=1e-12)
        env.close()
    venv.close()


def test_vector_get_attr_gives_the_reward_program_attributes_as_sync_does():
    venv = gym.make_vec("EurekaGo2-Trot-v0", num_envs=2)
    sync = gym.make_vec("EurekaGo2-Trot-v0", num_envs=2, vectorization_mode="sync")
    try:
        for name in ("reward_source", "reward_origin", "reward_components", "frame_skip"):
            assert venv.get_attr(name) == sync.get_attr(name), name
        assert venv.call("reward_origin") == sync.get_attr("reward_origin")
        with pytest.raises(AttributeError, match=r"^EurekaVecEnv.get_attr\('nope'\): .*reward_"):
            venv.get_attr("nope")
    finally:
        venv.close()
        sync.close()


def test_vector_resets_in_the_fused_block_equal_the_single_env():
    """The first observation of the few robots reset at a step comes from the core's fused
    reset block through the Eureka observation hook (two blocks at the first reset)."""
    from mimic_envs.envs.core import RESET_BLOCK

    n, steps = RESET_BLOCK + 2, 100
    venv = EurekaVecEnv("go2w", "FrontFlip", num_envs=n)  # the flip ends: robots truncate
    vobs, _ = venv.reset(seed=5)
    blocks, block_state = [], venv.core._reset_state
    fill = block_state.fill
    block_state.fill = lambda *a, **k: blocks.append(1) or fill(*a, **k)
    envs = [EurekaEnv("go2w", "FrontFlip") for _ in range(n)]
    for i, env in enumerate(envs):
        obs, _ = env.reset(seed=5 + i)
        np.testing.assert_allclose(obs, vobs[i], rtol=1e-6, atol=1e-6)
    actions = np.random.default_rng(1).uniform(-0.2, 0.2, (steps, n, 16)).astype(np.float32)
    resets = 0
    for t in range(steps):
        vo, vr, vterm, vtrunc, _ = venv.step(actions[t])
        for i, env in enumerate(envs):
            obs, reward, terminated, truncated, _ = env.step(actions[t, i])
            assert (terminated, truncated) == (vterm[i], vtrunc[i])
            assert reward == pytest.approx(vr[i], rel=1e-9, abs=1e-12)
            if terminated or truncated:
                obs, _ = env.reset()
                resets += 1
            np.testing.assert_allclose(obs, vo[i], rtol=1e-6, atol=1e-6)
    assert resets > 0 and blocks, "no reset went through the fused block"
    for env in envs:
        env.close()
    venv.close()


def test_close_stops_the_reward_child():
    for env in (
        gym.make("EurekaGo2-Trot-v0"),
        gym.make_vec("EurekaGo2-Trot-v0", num_envs=2, vectorization_mode="vector_entry_point"),
    ):
        env.reset(seed=0)
        runner = env.unwrapped.core.runner
        worker = runner._function._worker
        assert runner.running and worker.proc.poll() is None
        env.close()
        assert not runner.running
        deadline = time.monotonic() + 5.0
        while worker.proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.01)
        assert worker.proc.poll() is not None
        with pytest.raises(RewardProgramError, match="not running"):
            runner(sample_view(env.unwrapped.robot_spec, 2))


WIDE_BOUNDS = r"ignore:.*observation space (minimum|maximum) value is"
CHECK_CASES = [
    ("EurekaGo2-Trot-v0", "teacher"),
    ("EurekaGo2W-FrontFlip-v0", "student"),
    ("EurekaGo2W-CrabDiagonalScuttle-v0", "dict"),
]


@pytest.mark.filterwarnings(WIDE_BOUNDS)
@pytest.mark.parametrize(("env_id", "mode"), CHECK_CASES)
def test_gymnasium_and_sb3_env_checkers(env_id, mode):
    import warnings

    from gymnasium.utils.env_checker import check_env

    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env = gym.make(env_id, obs_mode=mode)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=".*observation space (minimum|maximum) value is")
        check_env(env.unwrapped, skip_render_check=True)
        sb3_checker.check_env(env.unwrapped, warn=True)
    env.close()


@pytest.mark.slow
@pytest.mark.filterwarnings(WIDE_BOUNDS)
@pytest.mark.parametrize("env_id", EXPECTED_IDS)
def test_every_id_passes_the_gymnasium_and_sb3_checkers(env_id):
    from gymnasium.utils.env_checker import check_env

    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    sb3_checker.check_env(env.unwrapped, warn=True)
    env.close()


def test_a_program_that_spins_is_stopped_by_its_cpu_limit_and_named():
    source = VALID.replace(
        "    return", f"    while np.any({LATE.replace('9.5', '2.5')}):\n        pass\n    return"
    )
    env = gym.make("EurekaGo2-Trot-v0", reward=source)
    env.reset(seed=0)
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    env.step(zero)
    env.step(zero)
    with pytest.raises(RewardProgramError) as info:
        env.step(zero)
    assert (info.value.kind, info.value.step) == ("timeout", 3)
    env.close()


def test_import_mimic_envs_does_not_import_reference_gen():
    import subprocess
    import sys

    code = (
        "import sys, gymnasium as gym, mimic_envs\n"
        "assert 'EurekaGo2-Trot-v0' in gym.registry\n"
        "print(sorted(m for m in sys.modules if m.startswith('reference_gen')))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_a_diverged_robot_gets_zero_reward_and_the_program_sees_finite_values():
    env = EurekaEnv("go2", "Trot", reward=VALID)
    env.reset(seed=0)
    env.data.qvel[0] = 1e5  # taken into the simulation by the next step: a blow-up
    _, reward, terminated, _, info = env.step(np.zeros(12, dtype=np.float32))
    assert info["diverged"] and terminated and info["termination_reason"] == "diverged"
    assert reward == 0.0 and set(info["reward_terms"].values()) == {0.0}
    view = env.step_view()
    assert all(np.all(np.isfinite(a)) for a in view.arrays().values())
    env.close()
