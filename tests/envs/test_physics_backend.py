"""The CPU physics backend: its single-robot path steps exactly as the rollout path does."""

from __future__ import annotations

import numpy as np
import pytest

from mimic_envs import robots
from mimic_envs.envs.physics import MujocoCpuBackend, compile_with_sensors, fall_body_names


@pytest.mark.parametrize("robot", ["go2", "go2w"])
def test_single_robot_mj_step_path_matches_rollout_bit_for_bit(robot):
    spec = robots.load(robot)
    model, s0 = compile_with_sensors(spec, fall_body_names(spec, True, False), None)
    one, batch = (MujocoCpuBackend(model, s0, n, num_threads=1) for n in (1, 2))
    rng = np.random.default_rng(0)
    for b in (one, batch):  # start off the default pose, moving
        b.qvel[:] = 0.3
        b.qpos[:, 2] += 0.05
    for _ in range(30):
        ctrl = model.actuator_ctrlrange.mean(axis=1) + rng.uniform(-0.3, 0.3, model.nu)
        one.step(ctrl[None], 4)
        batch.step(np.stack([ctrl, ctrl]), 4)  # N = 2 runs through mujoco.rollout
        np.testing.assert_array_equal(one.state[0], batch.state[0])
        np.testing.assert_array_equal(one.sensordata[0], batch.sensordata[0])
        np.testing.assert_array_equal(one.warmstart[0], batch.warmstart[0])
    batch.close()
