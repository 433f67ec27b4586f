"""`MimicVecEnv`: robot i equals a `gym.make` env, autoreset, isolation, bad input."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import mimic_envs  # noqa: F401
from mimic_envs.envs import MimicVecEnv
from mimic_envs.envs.physics import usable_cores

IDS = ("MimicGo2-Trot-v0", "MimicGo2W-FrontFlip-v0")  # cyclic Go2, non-cyclic Go2-W


def _flat(obs) -> np.ndarray:
    if isinstance(obs, dict):
        return np.concatenate([obs[k] for k in sorted(obs)])
    return obs


def _row(obs, i: int):
    return {k: v[i] for k, v in obs.items()} if isinstance(obs, dict) else obs[i]


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("mode", ["teacher", "student", "dict"])
def test_robot_i_lives_the_episode_of_gym_make_with_seed_plus_i(env_id, mode):
    """Same seeds and actions: identical observations, rewards, terms, ends and resets.

    Bit-identical except for float summation order in batched numpy reductions (an (N, k)
    reduction may vectorize differently from a (1, k) one), hence the 1e-9 tolerance; the
    physics of robot i does not depend on N (explicit per-robot solver warm start).
    """
    _check_robots_live_their_gym_make_episodes(env_id, mode, n=3, steps=300)


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("mode", ["teacher", "student"])
def test_fused_reset_block_matches_gym_make(env_id, mode):
    """The first observation after a reset comes from the fused block (term by term in
    ``gym.make``), in two blocks at the first reset of ``RESET_BLOCK + 2`` robots: the same
    episodes."""
    from mimic_envs.envs.core import RESET_BLOCK

    blocks = _check_robots_live_their_gym_make_episodes(env_id, mode, n=RESET_BLOCK + 2,
                                                        steps=120)  # fmt: skip
    assert blocks > 0, "no reset went through the fused block"


def _check_robots_live_their_gym_make_episodes(env_id: str, mode: str, n: int, steps: int):
    """Robot i of a batched env against ``gym.make`` with seed + i; returns how many resets
    computed their first observation in the fused reset block."""
    seed = 11
    venv = gym.make_vec(env_id, num_envs=n, obs_mode=mode, randomize=True)
    blocks = [0]
    block_state = venv.unwrapped.core._reset_state
    if block_state is not None:
        fill = block_state.fill

        def counted_fill(*args, **kwargs):
            blocks[0] += 1
            return fill(*args, **kwargs)

        block_state.fill = counted_fill
    envs = [gym.make(env_id, obs_mode=mode, randomize=True) for _ in range(n)]
    obs_v, info_v = venv.reset(seed=seed)
    for i, env in enumerate(envs):
        obs, info = env.reset(seed=seed + i)
        # the batched reset goes through the fused blocks (gym.make: term by term), whose
        # matrix products may round differently in the last bit
        np.testing.assert_allclose(_flat(obs), _flat(_row(obs_v, i)), rtol=0, atol=1e-12)
        np.testing.assert_array_equal(info["dr_params"], info_v["dr_params"][i])
    rng = np.random.default_rng(0)
    resets = 0
    for _ in range(steps):
        actions = rng.uniform(-0.6, 0.6, (n, *venv.single_action_space.shape))
        obs_v, rew_v, term_v, trunc_v, info_v = venv.step(actions)
        for i, env in enumerate(envs):
            obs, rew, term, trunc, info = env.step(actions[i])
            assert (term, trunc) == (term_v[i], trunc_v[i])
            assert (info["termination_reason"] or "") == info_v["termination_reason"][i]
            assert rew == pytest.approx(rew_v[i], abs=1e-9)
            for k, v in info["reward_terms"].items():
                assert v == pytest.approx(info_v["reward_terms"][k][i], abs=1e-9)
            if term or trunc:
                np.testing.assert_allclose(
                    _flat(obs), _flat(info_v["final_obs"][i]), rtol=0, atol=1e-6
                )
                obs, _ = env.reset()
                resets += 1
            np.testing.assert_allclose(_flat(obs), _flat(_row(obs_v, i)), rtol=0, atol=1e-6)
    assert resets > 0
    venv.close()
    return blocks[0]


def test_autoreset_is_same_step_with_the_final_observation_in_info():
    venv = gym.make_vec("MimicGo2-Trot-v0", num_envs=2)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    venv.reset(seed=0)
    actions = np.zeros((2, 12))
    actions[0] = 1.0  # robot 0 throws itself over; robot 1 holds the default pose
    for step in range(200):  # noqa: B007 (used after the loop)
        obs, _, term, trunc, info = venv.step(actions)
        if term[0] or trunc[0]:
            break
    assert term[0] or trunc[0]
    assert info["_final_obs"][0] and info["final_obs"][0].shape == obs[0].shape
    assert info["final_info"]["termination_reason"][0] != ""
    # the returned observation is the first one of the new episode, not the final one
    assert not np.array_equal(info["final_obs"][0], obs[0])
    assert venv.core.steps[0] == 0 and venv.core.steps[1] == step + 1
    venv.close()


def test_a_nan_or_huge_action_on_one_robot_affects_that_robot_alone():
    ref = gym.make_vec("MimicGo2-Trot-v0", num_envs=3)
    bad = gym.make_vec("MimicGo2-Trot-v0", num_envs=3)
    ref.reset(seed=4)
    bad.reset(seed=4)
    a = np.full((3, 12), 0.1)
    b = a.copy()
    b[1, 3] = np.nan
    b[2, :] = 1e9
    o1, r1, *_ = ref.step(a)
    o2, r2, *_, i2 = bad.step(b)
    np.testing.assert_array_equal(o1[0], o2[0])
    assert r1[0] == r2[0]
    assert list(i2["action_nan"]) == [False, True, False]
    assert np.isfinite(o2).all()
    assert not np.array_equal(o1[2], o2[2])  # clipped to 1, not ignored
    ref.close()
    bad.close()


def test_vector_info_holds_arrays_of_shape_n():
    venv = gym.make_vec("MimicGo2W-Trot-v0", num_envs=4, num_threads=1)
    assert isinstance(venv, MimicVecEnv)
    venv.reset(seed=0)
    *_, info = venv.step(np.zeros((4, 16)))
    assert all(v.shape == (4,) for v in info["reward_terms"].values())
    assert all(v.shape == (4,) for v in info["tracking_errors"].values())
    assert venv.observation_space.shape == (4, 203)
    venv.close()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"num_envs": 0}, "num_envs must be an integer >= 1, got 0"),
        ({"num_envs": 2.5}, "num_envs must be an integer >= 1, got 2.5"),
        ({"num_envs": 2, "num_threads": usable_cores() + 1}, "usable core"),
        ({"num_envs": 2, "rewad__joint_pos_weight": 1.0}, "unexpected keyword argument"),
    ],
)
def test_bad_constructor_input_is_one_clear_line(kwargs, message):
    with pytest.raises(ValueError, match=message) as exc:
        MimicVecEnv(robot="go2", skill="Trot", **kwargs)
    assert "\n" not in str(exc.value)


def test_wrong_action_shape_names_expected_and_given():
    venv = gym.make_vec("MimicGo2-Trot-v0", num_envs=2)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(2, 12\) .* got \(3, 12\)") as exc:
        venv.step(np.zeros((3, 12)))
    assert "\n" not in str(exc.value)
    venv.close()
