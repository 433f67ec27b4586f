"""`MimicVecEnv`'s two autoreset modes, its info at an episode's end, and the Gymnasium
vector-env contract around them (reset before step, seeds, bad reset input, action shapes)."""

from __future__ import annotations

import re

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from gymnasium.wrappers.vector import NormalizeObservation

import mimic_envs  # noqa: F401
from mimic_envs.envs import MimicVecEnv

ENV_ID = "MimicGo2-Trot-v0"


@pytest.mark.parametrize("env_id", [ENV_ID, "MimicGo2W-FrontFlip-v0"])
def test_next_step_robot_i_lives_the_episode_of_gym_make_reset_by_hand(env_id):
    """NEXT_STEP, randomization on (pushes, observation noise): the step after an episode's
    end is robot i's ``reset()``: the same observation, reward 0, no ending, and every later
    step as ``gym.make`` with seed + i (the reset drew nothing in the ignored step)."""
    n, seed = 3, 5
    venv = gym.make_vec(env_id, num_envs=n, randomize=True, autoreset_mode="NextStep")
    assert venv.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    envs = [gym.make(env_id, randomize=True) for _ in range(n)]
    obs_v, _ = venv.reset(seed=seed)
    for i, env in enumerate(envs):
        obs, _ = env.reset(seed=seed + i)
        np.testing.assert_allclose(obs, obs_v[i], rtol=0, atol=1e-12)
    rng = np.random.default_rng(1)
    pending = np.zeros(n, dtype=bool)
    resets = 0
    for _ in range(250):
        actions = rng.uniform(-0.6, 0.6, (n, *venv.single_action_space.shape))
        obs_v, rew_v, term_v, trunc_v, info_v = venv.step(actions)
        assert "final_obs" not in info_v
        for i, env in enumerate(envs):
            if pending[i]:
                obs, info = env.reset()
                resets += 1
                assert (rew_v[i], term_v[i], trunc_v[i]) == (0.0, False, False)
                assert info_v["termination_reason"][i] == ""
                assert np.isnan(info_v["reward_terms"]["reward_joint_pos"][i])
                assert info_v["reference_index"][i] == info["reference_index"]
                np.testing.assert_array_equal(info_v["dr_params"][i], info["dr_params"])
            else:
                obs, rew, term, trunc, info = env.step(actions[i])
                assert (term, trunc) == (term_v[i], trunc_v[i])
                assert rew == pytest.approx(rew_v[i], abs=1e-9)
                assert (info["termination_reason"] or "") == info_v["termination_reason"][i]
            np.testing.assert_allclose(obs, obs_v[i], rtol=0, atol=1e-6)
        pending = term_v | trunc_v
    assert resets > 0
    venv.close()


def test_same_step_info_state_keys_are_the_new_episode_and_final_info_the_finished_one():
    venv = gym.make_vec(ENV_ID, num_envs=2)
    single = gym.make(ENV_ID)
    venv.reset(seed=0)
    single.reset(seed=0)
    actions = np.zeros((2, 12))
    actions[0] = 1.0  # robot 0 throws itself over; robot 1 holds the default pose
    for _ in range(200):
        *_, term, trunc, info = venv.step(actions)
        *_, s_term, s_trunc, s_info = single.step(actions[0])
        if term[0] or trunc[0]:
            break
    assert (term[0] or trunc[0]) and (s_term or s_trunc)
    _, fresh = single.reset()
    final = info["final_info"]
    # the state keys describe the returned observation: the new episode's
    assert info["reference_index"][0] == fresh["reference_index"]
    assert info["phase"][0] == pytest.approx(fresh["phase"])
    assert info["cycle"][0] == 0
    # final_info: the finished step, copies (the top level changed after it)
    assert final["phase"][0] == pytest.approx(s_info["phase"])
    assert final["phase"] is not info["phase"]
    assert final["termination_reason"][0] == s_info["termination_reason"]
    # the step keys stay the finished step's at the top level too (they go with the reward)
    assert info["termination_reason"][0] == s_info["termination_reason"]
    assert info["reward_terms"]["reward_joint_pos"][0] == pytest.approx(
        s_info["reward_terms"]["reward_joint_pos"], abs=1e-9
    )
    # robot 1 did not reset: its state keys are as before
    assert info["reference_index"][1] == final["reference_index"][1]
    venv.close()


def test_gymnasium_observation_wrappers_take_the_next_step_mode():
    venv = NormalizeObservation(gym.make_vec(ENV_ID, num_envs=2, autoreset_mode="NextStep"))
    venv.reset(seed=0)
    for _ in range(60):
        obs, *_ = venv.step(np.ones((2, 12)))
    assert np.isfinite(obs).all()
    venv.close()
    with pytest.raises(ValueError, match="autoreset_mode"):
        NormalizeObservation(gym.make_vec(ENV_ID, num_envs=2))  # SAME_STEP: Gymnasium refuses


@pytest.mark.parametrize("mode", ["Disabled", "next", 3])
def test_an_autoreset_mode_it_does_not_implement_is_one_clear_line(mode):
    with pytest.raises(ValueError, match="autoreset_mode must be one of") as exc:
        MimicVecEnv(robot="go2", skill="Trot", num_envs=2, autoreset_mode=mode)
    assert "\n" not in str(exc.value)


def test_step_before_reset_needs_a_reset_and_after_close_says_closed():
    venv = gym.make_vec(ENV_ID, num_envs=2)
    with pytest.raises(gym.error.ResetNeeded):
        venv.step(np.zeros((2, 12)))
    venv.reset(seed=0)
    venv.step(np.zeros((2, 12)))
    venv.close()
    with pytest.raises(gym.error.ClosedEnvironmentError, match="make a new one"):
        venv.step(np.zeros((2, 12)))


def test_reset_seed_sets_np_random_seed():
    venv = gym.make_vec(ENV_ID, num_envs=2)
    venv.reset(seed=7)
    assert venv.np_random_seed == 7
    venv.close()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"options": {"phase": np.array([0.0, 0.5])}}, "phase' must be a number in \\[0, 1\\]"),
        ({"options": {"phase": 1.5}}, "phase' must be a number in \\[0, 1\\]"),
        ({"seed": [5, 6, -1]}, "-1"),
    ],
)
def test_bad_reset_input_is_refused_before_any_robot_changes(kwargs, message):
    venv = gym.make_vec(ENV_ID, num_envs=3)
    venv.reset(seed=0)
    core = venv.unwrapped.core
    generators = list(core.rngs)
    states = [g.bit_generator.state for g in generators]
    index = core.index.copy()
    with pytest.raises((ValueError, gym.error.Error), match=message):
        venv.reset(**kwargs)
    assert all(a is b for a, b in zip(core.rngs, generators, strict=True))
    assert [g.bit_generator.state for g in core.rngs] == states
    np.testing.assert_array_equal(core.index, index)
    venv.close()


@pytest.mark.parametrize("shape", [(12, 3), (36,), (3, 12, 1)])
def test_an_action_array_of_another_layout_is_refused_not_reshaped(shape):
    """(12, 3) or a flat (36,) would hand robot 0 entries meant for the others."""
    venv = gym.make_vec(ENV_ID, num_envs=3)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(3, 12\) .* got " + re.escape(str(shape))):
        venv.step(np.zeros(shape))
    venv.close()


@pytest.mark.parametrize("shape", [(3, 4), (12, 1), (1, 12)])
def test_gym_make_takes_only_an_action_of_its_shape(shape):
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must have shape \(12,\)"):
        env.unwrapped.step(np.zeros(shape))
    env.close()
