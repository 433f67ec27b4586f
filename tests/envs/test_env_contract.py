"""`gym.make` envs against Gymnasium's contract: copies, argument types, render rate, dict key
order, and a bad state on an episode's first step."""

from __future__ import annotations

import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.wrappers import FlattenObservation

import mimic_envs  # noqa: F401

ENV_ID = "MimicGo2-Trot-v0"


@pytest.mark.parametrize("copier", [copy.deepcopy, pickle.dumps, copy.copy])
@pytest.mark.parametrize("make", [gym.make, lambda i: gym.make_vec(i, num_envs=2)])
def test_copying_an_env_is_one_line_naming_the_way_to_make_another(copier, make):
    """A shallow copy too: it would share the core (physics, episode state) with the original,
    so that closing the copy closes the original."""
    env = make(ENV_ID)
    with pytest.raises(TypeError, match=r"cannot be pickled or copied .* gym\.make\(env\.spec\)"):
        copier(env.unwrapped)
    env.close()


def test_a_closed_env_says_it_is_closed_on_every_call():
    env, venv = gym.make(ENV_ID), gym.make_vec(ENV_ID, num_envs=2)
    env.reset(seed=0)
    venv.reset(seed=0)
    env.close()
    venv.close()
    closed = gym.error.ClosedEnvironmentError
    with pytest.raises(closed):
        env.unwrapped.reference_target()
    with pytest.raises(closed):
        venv.step(np.zeros((2, 12)))
    with pytest.raises(closed):
        venv.call("reference_target")


@pytest.mark.parametrize("value", ["False", "no", 0, 1.0])
def test_randomize_takes_a_bool_only(value):
    with pytest.raises((TypeError, ValueError), match="randomize"):
        gym.make(ENV_ID, randomize=value)


def test_render_fps_is_the_control_rate():
    assert gym.make(ENV_ID).unwrapped.metadata["render_fps"] == 50
    env = gym.make(ENV_ID, sim__frame_skip=10)
    assert env.unwrapped.metadata["render_fps"] == 25
    assert type(env.unwrapped).metadata["render_fps"] == 50  # the class default stays


def test_dict_observations_are_in_the_observation_space_order():
    env = gym.make(ENV_ID, obs_mode="dict")
    obs, _ = env.reset(seed=0)
    assert list(obs) == list(env.observation_space.spaces) == list(env.unwrapped.obs_layout)
    flat = FlattenObservation(gym.make(ENV_ID, obs_mode="dict"))
    flat_obs, _ = flat.reset(seed=0)
    np.testing.assert_array_equal(flat_obs, np.concatenate(list(obs.values())))


def test_a_bad_state_on_an_episodes_first_step_is_a_divergence():
    """MuJoCo resets it to time 0 in the first substep, where the time check cannot see it."""
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    env.unwrapped.data.qvel[:] = 1e6
    _, reward, terminated, _, info = env.step(np.zeros(12))
    assert info["termination_reason"] == "diverged" and info["diverged"] and terminated
    assert reward == 0.0
    venv = gym.make_vec(ENV_ID, num_envs=3)
    venv.reset(seed=0)
    venv.unwrapped.core.backend.qpos[1, 7] = np.nan
    _, reward, terminated, _, info = venv.step(np.zeros((3, 12)))
    assert list(info["final_info"]["diverged"]) == [False, True, False]
    assert list(terminated) == [False, True, False] and reward[1] == 0.0
    venv.close()


def test_numpy_scalars_pass_as_the_python_values_they_stand_for():
    env = gym.make(ENV_ID, randomize=np.True_, sim__frame_skip=np.int64(4))
    cfg = env.unwrapped.config
    assert cfg.randomization.enabled is True and type(cfg.sim.frame_skip) is int
    env.close()
