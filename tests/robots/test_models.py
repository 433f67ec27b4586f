"""The Go2 / Go2-W MJCF models and their RobotSpecs against the numbers of docs/robots.md."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from mimic_envs import robots
from mimic_envs.robots.kinematics import leg_fk, leg_ik

# docs/robots.md 1.2 (the same for Go2-W, 2.1)
HIP = (-1.0472, 1.0472)
THIGH_FRONT = (-1.5708, 3.4907)
THIGH_REAR = (-0.5236, 4.5379)
CALF = (-2.7227, -0.83776)
EXPECTED_RANGES = [HIP, THIGH_FRONT, CALF] * 2 + [HIP, THIGH_REAR, CALF] * 2

# docs/robots.md 1.5 (Go2, home pose) and 2.2 (Go2-W, robot_lab pose 0, 0.8, -1.5)
EXPECTED_EE = {
    "go2": [
        (0.1922, 0.142, -0.2664),
        (0.1922, -0.142, -0.2664),
        (-0.1946, 0.142, -0.2664),
        (-0.1946, -0.142, -0.2664),
    ],
    "go2w": [
        (0.1865, 0.142, -0.3216),
        (0.1865, -0.142, -0.3216),
        (0.1865 - 0.3868, 0.142, -0.3216),
        (0.1865 - 0.3868, -0.142, -0.3216),
    ],
}
EXPECTED_MASS = {"go2": 15.2, "go2w": 19.1}
EXPECTED_ACTUATORS = {"go2": 12, "go2w": 16}


@pytest.mark.parametrize("name", robots.ROBOT_NAMES)
def test_model_compiles_with_expected_actuators(name):
    spec = robots.load(name)
    model = spec.compile_model()
    assert model.nu == EXPECTED_ACTUATORS[name] == spec.num_actuators
    assert spec.num_joints == 12
    assert spec.num_wheels == (4 if name == "go2w" else 0)
    assert (
        0.02 % model.opt.timestep < 1e-12
        or abs(0.02 % model.opt.timestep - model.opt.timestep) < 1e-12
    )


@pytest.mark.parametrize("name", robots.ROBOT_NAMES)
def test_joint_ranges_match_facts(name):
    spec = robots.load(name)
    np.testing.assert_allclose(spec.joint_lower, [r[0] for r in EXPECTED_RANGES], atol=1e-6)
    np.testing.assert_allclose(spec.joint_upper, [r[1] for r in EXPECTED_RANGES], atol=1e-6)


@pytest.mark.parametrize("name", robots.ROBOT_NAMES)
def test_actuator_order_is_fl_fr_rl_rr_then_wheels(name):
    spec = robots.load(name)
    model = spec.compile_model()
    joints = [model.joint(model.actuator_trnid[k, 0]).name for k in range(model.nu)]
    legs = [
        f"{leg}_{j}_joint" for leg in ("FL", "FR", "RL", "RR") for j in ("hip", "thigh", "calf")
    ]
    wheels = [f"{leg}_wheel_joint" for leg in ("FL", "FR", "RL", "RR")] if name == "go2w" else []
    assert joints == legs + wheels


@pytest.mark.parametrize("name", robots.ROBOT_NAMES)
def test_pd_gains_and_torque_limits(name):
    spec = robots.load(name)
    assert np.all(spec.kp == 40) and np.all(spec.kd == 1)
    np.testing.assert_allclose(spec.torque_limit, np.tile([23.7, 23.7, 45.43], 4))
    np.testing.assert_allclose(spec.velocity_limit, np.tile([30.1, 30.1, 15.70], 4))
    if spec.has_wheels:
        assert spec.wheel_velocity_limit == pytest.approx(30.1)
        assert spec.wheel_torque_limit == pytest.approx(23.7)


@pytest.mark.parametrize("name", robots.ROBOT_NAMES)
def test_home_fk_matches_facts_within_5mm(name):
    spec = robots.load(name)
    model = spec.compile_model()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    data.qpos[:3] = 0.0  # base at the origin, identity orientation (docs/robots.md 1.5)
    mujoco.mj_kinematics(model, data)
    ee = np.array([data.site(s).xpos for s in spec.end_effector_sites])
    np.testing.assert_allclose(ee, EXPECTED_EE[name], atol=0.005)
    # the analytic leg FK used by the executor agrees with MuJoCo exactly
    np.testing.assert_allclose(leg_fk(spec, spec.default_pose), ee, atol=1e-9)


@pytest.mark.parametrize("name", robots.ROBOT_NAMES)
def test_total_mass_matches_facts(name):
    assert robots.load(name).mass == pytest.approx(EXPECTED_MASS[name], rel=0.02)


@pytest.mark.parametrize("name", robots.ROBOT_NAMES)
def test_holds_default_pose(name):
    """Hold the home pose under PD (wheels servoed to zero) for 2 s: the robot stays up."""
    spec = robots.load(name)
    model = spec.compile_model()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    data.ctrl[:12] = spec.default_pose
    data.ctrl[12:] = 0.0
    steps = round(2.0 / model.opt.timestep)
    last = round(0.5 / model.opt.timestep)
    allowed = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in spec.contact_geoms}
    floor = model.geom("floor").id
    trace = np.empty((steps, 3))
    for i in range(steps):
        mujoco.mj_step(model, data)
        trace[i] = data.qpos[:3]
        for c in data.contact[: data.ncon]:
            other = c.geom2 if c.geom1 == floor else c.geom1
            assert other in allowed, (
                f"{model.geom(other).name} touched the ground at t={i * model.opt.timestep:.3f}s"
            )
    assert np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))
    tail = trace[-last:]
    assert np.linalg.norm(tail - tail[-1], axis=1).max() < 0.005, (
        "base still moving in the last 0.5 s"
    )
    z = data.qpos[2]
    assert z > 0.75 * spec.standing_height
    # the settled height recorded in the spec is what this test measures
    assert z == pytest.approx(spec.settled_height, abs=0.005)


@pytest.mark.parametrize("name", robots.ROBOT_NAMES)
def test_ik_inverts_fk(name):
    spec = robots.load(name)
    rng = np.random.default_rng(0)
    q = np.tile(spec.default_pose, (64, 1)) + rng.uniform(-0.4, 0.4, (64, 12))
    res = leg_ik(spec, leg_fk(spec, q))
    assert res.reachable.all()
    np.testing.assert_allclose(res.joint_pos, q, atol=1e-9)


def test_ik_reports_unreachable_target():
    spec = robots.load("go2")
    feet = leg_fk(spec, spec.default_pose)
    feet[0, 2] = -0.8  # 0.8 m below the base: further than the 0.426 m leg
    res = leg_ik(spec, feet)
    assert not res.reachable[0] and res.reachable[1:].all()
    assert res.error[0] > 0.3


def test_unknown_robot_name_lists_known_ones():
    with pytest.raises(ValueError, match=r"unknown robot 'go3'; choose one of: go2, go2w"):
        robots.load("go3")


def test_robot_name_aliases():
    assert robots.load("Go2W") is robots.load("go2w")
    assert robots.normalize_name("GO2") == "go2"


def test_missing_model_path_names_file_and_fix(tmp_path):
    missing = tmp_path / "nope.xml"
    with pytest.raises(
        FileNotFoundError, match=r"robot model file not found: .*nope\.xml; pass the path"
    ):
        robots.load("go2", xml_path=missing)


def test_malformed_model_names_file_and_fix(tmp_path):
    bad = tmp_path / "broken.xml"
    bad.write_text("<mujoco><worldbody><body></mujoco>")
    with pytest.raises(
        ValueError, match=r"robot model .*broken\.xml does not compile in MuJoCo: .*fix the MJCF"
    ):
        robots.load("go2", xml_path=bad)


def test_model_without_matching_joints_is_rejected(tmp_path):
    other = tmp_path / "other.xml"
    other.write_text(
        '<mujoco><worldbody><body><freejoint/><geom size="0.1"/></body></worldbody></mujoco>'
    )
    with pytest.raises(ValueError, match=r"has no joint named 'FL_hip_joint'"):
        robots.load("go2", xml_path=other)
