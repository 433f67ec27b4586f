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


@pytest.mark.parametrize("threads", [1, 2])
def test_reset_forward_gives_the_sensors_of_a_full_mj_forward(threads):
    """``forward`` skips the constraint solver's iterations: the contacts found and the
    actuator forces (the sensors kept) are those of a full ``mj_forward``."""
    import mujoco

    from mimic_envs.envs.physics import usable_cores

    if threads > usable_cores():
        pytest.skip(f"needs {threads} cores")
    spec = robots.load("go2w")
    model, s0 = compile_with_sensors(spec, fall_body_names(spec, True, False), None)
    b = MujocoCpuBackend(model, s0, 3, num_threads=threads)
    rng = np.random.default_rng(1)
    b.qpos[:, 2] -= np.array([0.0, 0.05, 0.12])  # feet (and more) pressed into the floor
    b.qpos[:, 7:] += rng.uniform(-0.3, 0.3, (3, model.nq - 7))
    ctrl = model.actuator_ctrlrange.mean(axis=1) + rng.uniform(-0.5, 0.5, (3, model.nu))
    b.forward(np.arange(3), ctrl)
    data = mujoco.MjData(model)
    for i in range(3):
        mujoco.mj_setState(model, data, b.state[i], mujoco.mjtState.mjSTATE_FULLPHYSICS)
        data.ctrl[:] = ctrl[i]
        mujoco.mj_forward(model, data)
        assert data.solver_niter[0] > 0
        np.testing.assert_array_equal(b.sensordata[i], data.sensordata)
    assert b.sensordata[:, s0 : s0 + 4].sum() > 0, "no contact: the test checks nothing"
    assert model.opt.iterations == mujoco.MjModel.from_xml_path(str(spec.xml_path)).opt.iterations
    b.close()


def test_solver_free_sensors_recognizes_the_env_sensors_only():
    import mujoco

    from mimic_envs.envs.physics import solver_free_sensors

    spec = robots.load("go2")
    model, _ = compile_with_sensors(spec, fall_body_names(spec, True, False), None)
    assert solver_free_sensors(model)
    ms = mujoco.MjSpec.from_file(str(spec.xml_path))
    s = ms.add_sensor()
    s.type, s.objtype, s.objname = (mujoco.mjtSensor.mjSENS_ACCELEROMETER,
                                    mujoco.mjtObj.mjOBJ_SITE, ms.sites[0].name)  # fmt: skip
    assert not solver_free_sensors(ms.compile())
