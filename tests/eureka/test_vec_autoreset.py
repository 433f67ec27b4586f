"""The Eureka vec envs take ``autoreset_mode`` as ``MimicVecEnv`` does."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.wrappers.vector import NormalizeObservation

import mimic_envs  # noqa: F401


def test_a_eureka_vec_env_runs_next_step_under_gymnasiums_observation_wrappers():
    venv = gym.make_vec("EurekaGo2-Trot-v0", num_envs=2, autoreset_mode="NextStep")
    assert venv.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    wrapped = NormalizeObservation(venv)
    wrapped.reset(seed=0)
    ends = 0
    for _ in range(80):
        obs, reward, terminated, truncated, _ = wrapped.step(np.ones((2, 12)))
        ends += int((terminated | truncated).sum())
    assert ends > 0 and np.isfinite(obs).all() and np.isfinite(reward).all()
    wrapped.close()
