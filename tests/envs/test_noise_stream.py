"""Observation noise draws one number per noisy entry, so that a noise-free channel (added or
removed) leaves every robot's random stream, and with it its pushes and later noise, alone."""

import copy

import gymnasium as gym
import numpy as np

import mimic_envs  # noqa: F401  (registers the env ids)


def test_noise_draws_one_number_per_noisy_entry_only():
    env = gym.make("MimicGo2-Trot-v0", randomize=True)
    env.reset(seed=3)
    core = env.unwrapped.core
    noisy = np.flatnonzero(core._noise)
    assert 0 < len(noisy) < len(core._noise)  # some channels are noise-free
    expected = copy.deepcopy(core.rngs[0])
    pool = np.zeros((1, len(core._noise)))
    core._add_noise(pool, np.zeros(1, dtype=np.intp))
    draws = expected.uniform(-1.0, 1.0, size=len(noisy))
    np.testing.assert_array_equal(pool[0, noisy], core._noise[noisy] * draws)
    assert not pool[0, np.flatnonzero(core._noise == 0)].any()
    assert core.rngs[0].uniform() == expected.uniform()  # both streams at the same place
    env.close()
