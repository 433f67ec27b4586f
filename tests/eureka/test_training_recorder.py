"""The checkpoint records and the policy rollout, on the point-robot stand-in env (no PPO)."""

from __future__ import annotations

import math

import numpy as np
from fake_eureka_env import EPISODE_STEPS, FakeEurekaVecEnv
from test_search import PROGRAM

from reference_gen.eureka.fitness import evaluate_fitness
from reference_gen.eureka.policy_rollout import policy_rollout
from reference_gen.eureka.training_recorder import RecordingVecEnv, read_records


class Glide:
    """Asks every robot for ``speed`` m/s."""

    obs_mode = "teacher"

    def __init__(self, speed: float):
        self.speed = speed

    def act(self, obs):
        a = np.zeros((len(obs), 12), dtype=np.float32)
        a[:, 0] = self.speed
        return a


def test_records_hold_each_window_and_a_last_partial_one(tmp_path):
    path = tmp_path / "checkpoints.json"
    env = RecordingVecEnv(FakeEurekaVecEnv(4, PROGRAM.format(speed=0.6)), path, [40, 80, 400])
    env.reset(seed=0)
    for _ in range(30):  # 120 env steps: two checkpoints, then 40 steps of a third window
        env.step(Glide(0.5).act(np.zeros((4, 3))))
    assert [r.env_steps for r in read_records(path)] == [40, 80]
    env.close()
    records = read_records(path)
    assert [r.env_steps for r in records] == [40, 80, 120]
    speed = math.exp(-((0.5 - 0.6) ** 2) / 0.25)
    for r in records:
        assert abs(r.components["speed"] - speed) < 1e-9 and r.components["upright"] == 0.0
    # episodes last 25 steps: no episode ended in the first two windows (the return so far of
    # the running ones), all four in the third
    assert [r.episodes for r in records] == [0, 0, 4]
    assert abs(records[0].episode_return - 10 * speed) < 1e-9
    assert abs(records[2].episode_return - EPISODE_STEPS * speed) < 1e-9


def test_a_policy_rollout_is_one_episode_of_each_robot():
    env = FakeEurekaVecEnv(3, PROGRAM.format(speed=0.6))
    rollout = policy_rollout(Glide(0.5), env, robot="go2", skill="Trot", seed=0)
    assert (rollout.num_steps, rollout.num_robots) == (EPISODE_STEPS, 3)
    assert np.allclose(rollout.base_pos[-1, :, 0], 0.5 * EPISODE_STEPS * 0.02)  # not reset
    assert (
        evaluate_fitness(rollout).value
        > evaluate_fitness(policy_rollout(Glide(0.1), env, robot="go2", skill="Trot")).value
    )
