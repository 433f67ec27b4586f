"""The robot description and the program contract say what the executor really does: the
thigh-joint offset, where a tilted wheel touches, the reach and what the IK does beyond it,
exact rolling vs turning scrub, contact flags, and the plan deciding AERIAL."""

from __future__ import annotations

import re
import textwrap

import mujoco
import numpy as np
import pytest

from mimic_envs.ground import rotations
from mimic_envs.robots import load as load_robot
from reference_gen import check_program
from reference_gen.agents import requests as agents
from reference_gen.validation.unit_tests import clearance_from_arrays


def _flat(text: str) -> str:
    return " ".join(text.split())


def test_robot_description_gives_the_thigh_joints_from_the_model():
    for robot in ("go2", "go2w"):
        spec = load_robot(robot)
        model = spec.compile_model()
        text = agents.robot_context(spec)
        for leg in ("FL", "FR", "RL", "RR"):
            hip = model.body(f"{leg}_hip").pos
            thigh = hip + model.body(f"{leg}_thigh").pos  # thigh body is a child of the hip
            assert f"{leg} ({thigh[0]:+.4f}, {thigh[1]:+.4f}, {thigh[2]:+.4f})" in text
        assert "thigh joint sits 0.0955 m outward from it along the hip's y axis" in text


def test_tilted_wheel_rule_matches_the_executor_clearance():
    spec = load_robot("go2w")
    text = _flat(agents.robot_context(spec))
    assert "sin(tilt) = cos(pitch) x sin(hip angle + roll)" in text
    stated = dict((float(a), float(z)) for z, a in re.findall(r"(0\.\d{4}) m at (0\.\d) rad", text))
    assert set(stated) == {0.1, 0.2, 0.3}
    for hip, axle_z in stated.items():
        joint_pos = np.array(spec.default_pose)[None]
        joint_pos[0, 0] = hip
        foot = np.zeros((1, 4, 3))
        foot[0, :, 2] = axle_z
        quat = rotations.quat_from_euler(np.zeros((1, 3)))
        clearance = clearance_from_arrays(spec, foot, joint_pos, quat)
        assert abs(clearance[0, 0]) < 1e-4  # the stated axle height touches the ground
    # with base roll and pitch too
    roll, pitch, hip = 0.1, 0.3, 0.05
    sin_tilt = np.cos(pitch) * np.sin(hip + roll)
    joint_pos = np.array(spec.default_pose)[None]
    joint_pos[0, 0] = hip
    foot = np.zeros((1, 4, 3))
    foot[0, :, 2] = spec.end_effector_radius * np.sqrt(1 - sin_tilt**2)
    quat = rotations.quat_from_euler(np.array([[roll, pitch, 0.0]]))
    assert abs(clearance_from_arrays(spec, foot, joint_pos, quat)[0, 0]) < 1e-9


def test_tyre_geometry_in_the_description_comes_from_the_model():
    spec = load_robot("go2w")
    model = spec.compile_model()
    gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "FL_wheel")
    width = 2 * model.geom_size[gid][1] * 100
    outboard = abs(model.geom_pos[gid][1]) * 100
    text = _flat(agents.robot_context(spec))
    assert f"tyre is {width:.1f} cm wide and centred {outboard:.2f} cm outboard" in text


PROGRAM = textwrap.dedent(
    """
    import numpy as np

    DURATION = 2.0
    CYCLIC = False
    AERIAL = False
    H = {height}


    def base_position(phi):
        return (0.0, 0.0, H)


    def base_orientation(phi):
        return (0.0, 0.0, 0.0)


    def foot_positions(phi):
        z = 0.086 - H
        return np.array(
            [[0.1934, 0.142, z - {extra} * phi], [0.1934, -0.142, z],
             [-0.1934, 0.142, z], [-0.1934, -0.142, z]]
        )
    """
)


def _numbers(text: str) -> dict[str, float]:
    reach = re.search(r"between (0\.\d+) m \(knee folded.*?and (0\.\d+) m \(the knee", text)
    straight = re.search(r"straight-leg length (0\.\d+) m", text)
    slack = re.search(r"up to (\d+) cm beyond", text)
    return {
        "min": float(reach.group(1)),
        "max": float(reach.group(2)),
        "straight": float(straight.group(1)),
        "slack": float(slack.group(1)) / 100,
    }


@pytest.mark.parametrize(
    ("where", "outcome"),
    [
        ("inside", "pass"),
        ("beyond_knee", "calf"),
        ("within_slack", "calf"),
        ("beyond_slack", "unreachable"),
    ],
)
def test_reach_rules_in_the_description_are_what_execution_does(where, outcome):
    text = _flat(agents.robot_context(load_robot("go2w")))
    n = _numbers(text)
    # FL's target is straight below its thigh joint: the distance is H - 0.086 + extra at phi = 1
    distance = {
        "inside": n["max"] - 0.02,
        "beyond_knee": (n["max"] + n["straight"]) / 2,
        "within_slack": n["straight"] + n["slack"] / 2,
        "beyond_slack": n["straight"] + 2 * n["slack"],
    }[where]
    height = 0.086 + n["max"] - 0.03
    source = PROGRAM.format(height=height, extra=distance - (height - 0.086))
    report = check_program(source, "go2w", config="C2")
    if outcome == "pass":
        assert report.passed, report.summary()
    elif outcome == "calf":
        assert report.error is None  # not a reach error: the IK solves (or stretches) it
        assert not report.tests["joint_limits"].passed
        assert "FL_calf_joint" in report.tests["joint_limits"].message
    else:
        assert report.error is not None and report.error.kind == "unreachable"
        assert "FL" in report.error.message


def test_program_contract_states_the_rules_the_trial_found_missing():
    contract = _flat(agents.load_prompt("program_contract"))
    assert "is an error, not a clamp" not in contract
    assert "never moves a target" in contract
    # skid-steer scrub when turning is allowed; the rolling part must be exact
    assert "skid-steer scrub is expected and allowed" in contract
    assert "The rolling part must be exact" in contract
    assert "wheel velocity is `-w * y / wheel_radius`" in contract
    # contact flags: within the contact distance (filled in from the unit-test settings) and
    # planted, and what that does to the duty factor
    assert "within {{contact_cm}} cm of the ground and it is planted" in contract
    assert "longer than the intended duty factor" in contract
    # AERIAL: the plan decides
    assert "is aerial is decided by the plan's contact phases" in contract


def test_spin_in_place_wheel_speed_rule_rolls_without_along_track_slip():
    """The contract's spin rule: a wheel at (x, y) spinning at w rolls -w*y/r along its heading."""
    spec = load_robot("go2w")
    r = spec.end_effector_radius
    w = 1.5
    for x, y in ((0.19, 0.142), (-0.20, -0.142)):
        velocity = w * np.array([-y, x])  # base frame, spin about the base centre
        wheel = -w * y / r
        along_slip = velocity[0] - wheel * r  # contact point speed along the heading
        assert abs(along_slip) < 1e-12 and abs(velocity[1]) > 0  # only sideways scrub remains


def test_planner_and_modifier_prompts_ask_for_what_the_harness_parses():
    spec = load_robot("go2w")
    planner = _flat(agents.planner_request("hop", spec).system)
    assert "`AERIAL: yes` or `AERIAL: no`" in planner
    assert "`phi | name | FL | FR | RL | RR | what happens`" in planner
    modifier = agents.modifier_request(
        "hop", spec, "plan", "prog", "report", "feedback", next_attempt=2, max_attempts=4
    ).system
    assert "<revised_plan>" in modifier and "</revised_plan>" in modifier
    direct = agents.coder_request("hop", spec, None).user_text
    assert "NAME: <SkillName>" in direct


def test_program_contract_states_the_sandbox_limits_the_code_uses():
    """The contract's CPU limit is the sandbox's (its jump and closure bounds:
    tests/generation/test_continuity.py)."""
    from reference_gen.sandbox import SandboxLimits

    spec = load_robot("go2")
    contract = _flat(agents.coder_request("trot", spec, plan="plan", config="C4").system)
    assert "few seconds" not in contract
    assert f"may use {SandboxLimits().cpu_s:g} s of CPU time" in contract
    assert "Define either `foot_positions` or `joint_positions`, not both" in contract
