"""Fixtures of the generation tests."""

from __future__ import annotations

from collections.abc import Callable

import mujoco
import numpy as np
import pytest

from mimic_envs.ground import rotations
from mimic_envs.robots import LEGS
from mimic_envs.robots import load as load_robot

WHEEL_RADIUS = 0.086


def mujoco_along_track_slip(ref) -> tuple[np.ndarray, np.ndarray]:
    """(T+1, 4) along-track velocity of each wheel's lowest point, m/s, from MuJoCo's own
    Jacobians (independent of reference_gen.validation.slip), and the (T+1, 4) clearance."""
    spec = load_robot("go2w")
    model = spec.compile_model()
    data = mujoco.MjData(model)
    wheels = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{leg}_wheel") for leg in LEGS]
    sites = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"{leg}_foot") for leg in LEGS]
    bodies = [model.geom_bodyid[g] for g in wheels]
    out = np.zeros((ref.num_frames, 4))
    cl = np.zeros((ref.num_frames, 4))
    jac = np.zeros((3, model.nv))
    for t in range(ref.num_frames):
        data.qpos[:] = spec.home_qpos
        data.qpos[:3], data.qpos[3:7] = ref.base_pos[t], ref.base_quat[t]
        data.qpos[spec.leg_qpos_adr] = ref.joint_pos[t]
        data.qvel[:] = 0.0
        data.qvel[:3] = ref.base_lin_vel[t]
        data.qvel[3:6] = rotations.quat_rotate_inverse(ref.base_quat[t], ref.base_ang_vel[t])
        data.qvel[spec.leg_dof_adr] = ref.joint_vel[t]
        data.qvel[spec.wheel_dof_adr] = ref.wheel_vel[t]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        for k, (g, site, b) in enumerate(zip(wheels, sites, bodies, strict=True)):
            axis = data.geom_xmat[g].reshape(3, 3)[:, 2]  # cylinder axis = wheel axis
            down = np.array([0.0, 0.0, -1.0]) + axis[2] * axis
            down /= np.linalg.norm(down)
            cl[t, k] = data.site_xpos[site][2] + WHEEL_RADIUS * down[2]  # the executor's disc
            point = data.geom_xpos[g] + WHEEL_RADIUS * down  # where the simulated tyre touches
            mujoco.mj_jac(model, data, jac, None, point, b)
            v = jac @ data.qvel
            heading = np.cross(axis, [0.0, 0.0, 1.0])
            out[t, k] = v @ (heading / np.linalg.norm(heading))
    return out, cl


@pytest.fixture
def wheel_slip_mujoco() -> Callable:
    """``f(ref) -> (along, clearance)``: Go2-W contact-point slip from MuJoCo's Jacobians."""
    return mujoco_along_track_slip
