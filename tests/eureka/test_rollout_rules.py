"""Scoring rollouts: a Mimic env's follows the Eureka envs' episode rules, and every policy
rollout records how long each robot's episode ran."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import mimic_envs  # noqa: F401  (registers the ids)
from mimic_envs.robots import load
from reference_gen.eureka.env_core import EUREKA_DEFAULTS
from reference_gen.eureka.fitness import evaluate_fitness
from reference_gen.eureka.mimic_rollout import ROLLOUT_DEFAULTS, mimic_policy_rollout
from reference_gen.eureka.policy_rollout import eureka_policy_rollout, policy_rollout
from reference_gen.eureka.replay import standing_still
from reference_gen.eureka.rollout import Rollout
from reference_gen.eureka.step_view import FIELDS
from reference_gen.sandbox import isolation


class Zero:
    """Holds the default pose: drifts off the trot reference at once, never falls."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        return np.zeros((obs.shape[0], 12))


@pytest.mark.skipif(isolation.machine() is None, reason="the Eureka envs need seccomp")
def test_the_scoring_rollout_takes_the_eureka_envs_own_settings():
    assert ROLLOUT_DEFAULTS == {**EUREKA_DEFAULTS, "num_threads": 1}
    kwargs = {"num_envs": 1, "vectorization_mode": "vector_entry_point"}
    mimic = gym.make_vec("MimicGo2-Trot-v0", **kwargs, **ROLLOUT_DEFAULTS)
    eureka = gym.make_vec("EurekaGo2-Trot-v0", **kwargs)
    try:
        for key in EUREKA_DEFAULTS:
            group, _, name = key.partition("__")
            configs = (env.unwrapped.config for env in (mimic, eureka))
            assert len({getattr(getattr(c, group), name) for c in configs}) == 1, key
    finally:
        mimic.close()
        eureka.close()


def test_a_mimic_rollout_has_no_termination_on_tracking_error():
    assert ROLLOUT_DEFAULTS["termination__max_root_pos_error"] is None
    assert ROLLOUT_DEFAULTS["termination__max_root_rot_error"] is None
    full = mimic_policy_rollout(Zero(), "MimicGo2-Trot-v0", robots=2, seed=3)
    # Trot is cyclic: only the 20 s time limit ends a robot that stands
    assert full.num_steps == 1000 and full.episode_steps == (1000, 1000)
    assert full.length_summary() == {
        "steps": 1000, "seconds": 20.0, "episode_steps": [1000, 1000], "mean_episode_s": 20.0,
    }  # fmt: skip
    # with the Mimic env's own tracking limit the episode is cut short (what was scored before)
    cut = mimic_policy_rollout(
        Zero(), "MimicGo2-Trot-v0", robots=2, seed=3, termination__max_root_pos_error=0.5
    )
    assert cut.num_steps < 100 and max(cut.episode_steps) == cut.num_steps


@pytest.mark.skipif(isolation.machine() is None, reason="the Eureka envs need seccomp")
def test_mimic_and_eureka_rollouts_of_one_policy_run_alike():
    mimic = mimic_policy_rollout(Zero(), "MimicGo2-Trot-v0", robots=2, seed=5)
    env = gym.make_vec("EurekaGo2-Trot-v0", num_envs=2, vectorization_mode="vector_entry_point")
    try:
        eureka = policy_rollout(Zero(), env, robot="go2", skill="Trot", seed=5)
    finally:
        env.close()
    made = eureka_policy_rollout(
        Zero(), "EurekaGo2-Trot-v0", reward=env.unwrapped.reward_source, robot="go2",
        skill="Trot", robots=2, seed=5,
    )  # fmt: skip
    assert mimic.episode_steps == eureka.episode_steps == made.episode_steps
    assert evaluate_fitness(mimic).value == pytest.approx(evaluate_fitness(eureka).value)
    np.testing.assert_allclose(made.base_pos, eureka.base_pos)


def test_episode_steps_must_fit_the_rollout():
    still = standing_still(load("go2"), 5)  # one robot: make it two
    arrays = {f.name: np.concatenate([getattr(still, f.name)] * 2, axis=1) for f in FIELDS}
    arrays |= {"dt": still.dt, "robot": "go2"}
    ok = Rollout(**arrays, episode_steps=(5, 2))
    assert ok.episode_steps == (5, 2) and ok.length_summary()["mean_episode_s"] == 3.5 * ok.dt
    with pytest.raises(ValueError, match=r"one length in 1\.\.5 per robot"):
        Rollout(**arrays, episode_steps=(6, 1))
    with pytest.raises(ValueError, match=r"one length in 1\.\.5 per robot"):
        Rollout(**arrays, episode_steps=(5,))
