"""Task-agnostic unit tests and the executor, driven by planted good and bad programs."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mimic_envs.robots import load as load_robot
from reference_gen import check_program, run_unit_tests
from reference_gen.validation.unit_tests import CONFIGS

# A standing program: base at standing height - 2 cm, feet under the hips, touching the ground.
TEMPLATE = """
import math
import numpy as np

DURATION = 1.0
CYCLIC = {cyclic}
AERIAL = {aerial}

def base_position(phi):
    return (0.0, 0.0, {z})

def base_orientation(phi):
    return (0.0, 0.0, 0.0)

def foot_positions(phi):
    z = {foot_z}
    feet = np.array([[0.19, 0.142, z], [0.19, -0.142, z], [-0.19, 0.142, z], [-0.19, -0.142, z]])
    {extra}
    return feet
"""


def program(robot="go2", z=None, foot_z=None, extra="pass", cyclic=True, aerial=False):
    spec = load_robot(robot)
    z = spec.standing_height - 0.02 if z is None else z
    foot_z = f"{spec.end_effector_radius} - {z}" if foot_z is None else foot_z
    return TEMPLATE.format(z=z, foot_z=foot_z, extra=extra, cyclic=cyclic, aerial=aerial)


@pytest.mark.parametrize("robot", ["go2", "go2w"])
def test_good_program_passes_every_test(robot):
    report = check_program(program(robot), robot)
    assert report.passed, report.summary()
    assert report.error is None
    assert set(report.tests) == {
        "base_height",
        "joint_limits",
        "feet_air_time",
        "ground_penetration",
    }
    assert report.score == pytest.approx(3.0)  # +1 height, 0 joints, +1 air time, +1 penetration
    ref = report.reference
    assert ref.num_frames == 150 and ref.robot == robot
    assert ref.contacts.all()
    assert ref.meta["unit_tests"]["passed"] is True
    assert "def foot_positions" in ref.meta["program"]
    # world-frame feet from MuJoCo FK sit at their radius above the ground
    np.testing.assert_allclose(
        ref.foot_pos[..., 2], load_robot(robot).end_effector_radius, atol=1e-9
    )


def test_report_json_matches_contract():
    report = check_program(program(), "go2")
    d = json.loads(json.dumps(report.to_dict()))
    assert set(d) == {"passed", "score", "config", "tests", "error", "figures"}
    assert d["config"] == "C4" and d["error"] is None
    for t in d["tests"].values():
        assert set(t) == {"value", "passed", "message"}
    # the checks beyond the paper are reported under C4, not gated on
    assert set(d["figures"]) == {"foot_slip", "wheel_slip", "joint_speed", "dynamic_plausibility"}
    for t in d["figures"].values():
        assert {"value", "passed", "message", "details"} == set(t)


def test_base_too_low_fails_base_height():
    report = check_program(program(z=0.08, foot_z="0.022 - 0.08"), "go2")
    t = report.tests["base_height"]
    assert not report.passed and not t.passed and t.value == -1.0
    assert "below 0.10 m at frames 0-149" in t.message


def test_base_too_high_fails_base_height():
    # twice the Go2 standing height is 0.577 m; the feet dangle (AERIAL so air time is skipped)
    report = check_program(program(z=0.7, foot_z="-0.3", aerial=True), "go2")
    t = report.tests["base_height"]
    assert t.value == -1.0 and "above 2x standing height 0.577 m" in t.message


JOINT_PROGRAM = """
DURATION = 1.0
CYCLIC = False
AERIAL = True

def base_position(phi):
    return (0.0, 0.0, 0.25)

def base_orientation(phi):
    return (0.0, 0.0, 0.0)

def joint_positions(phi):
    q = [0.0, 0.9, -1.8] * 4
    q[2] = -1.8 + 1.3 * min(max((phi - 0.3) / 0.2, 0.0), 1.0)  # FL calf past its -0.838 limit
    q[6] = 1.2                            # RL hip past its 1.047 limit
    return q
"""


def test_joint_violation_counts_joints():
    report = check_program(JOINT_PROGRAM, "go2")
    t = report.tests["joint_limits"]
    assert not t.passed and t.value == -2.0
    assert "2 joint(s) violate their limits" in t.message
    assert (
        "FL_calf_joint (range -2.723..-0.838, off by up to 0.338 rad at frames 67-149)" in t.message
    )
    assert "RL_hip_joint" in t.message


def test_one_foot_penetrating_is_a_small_penalty():
    extra = "feet[3, 2] -= 0.05"
    t = check_program(program(extra=extra), "go2").tests["ground_penetration"]
    assert not t.passed and t.value == pytest.approx(-0.25)
    assert "RR sink up to 0.050 m" in t.message


def test_all_feet_penetrating_is_the_worst():
    t = check_program(program(extra="feet[:, 2] -= 0.05"), "go2").tests["ground_penetration"]
    assert t.value == -1.0 and "all four end effector(s) penetrate" in t.message


def test_wheel_penetration_uses_the_wheel_rim():
    # Go2-W: wheel axles 3 cm lower than touching -> the rims sink 3 cm
    t = check_program(program("go2w", extra="feet[:, 2] -= 0.03"), "go2w").tests[
        "ground_penetration"
    ]
    assert t.value == -1.0 and "0.030 m" in t.message


def test_feet_in_the_air_fail_air_time_unless_aerial():
    extra = "feet[:, 2] += 0.1 * min(max((phi - 0.25) / 0.1, 0.0), 1.0)"
    report = check_program(program(extra=extra, cyclic=False), "go2")
    t = report.tests["feet_air_time"]
    assert not t.passed and t.value == -1.0
    assert (
        "no end effector in contact in 73% of frames" in t.message and "AERIAL = True" in t.message
    )
    aerial = check_program(program(extra=extra, cyclic=False, aerial=True), "go2")
    assert aerial.tests["feet_air_time"].passed
    assert "skipped: aerial skill" in aerial.tests["feet_air_time"].message
    # the aerial= argument overrides the program's constant
    overridden = check_program(program(extra=extra, cyclic=False), "go2", aerial=True)
    assert overridden.tests["feet_air_time"].passed


def test_unreachable_foot_targets_are_an_error():
    report = check_program(program(extra="feet[2, 2] = -0.9"), "go2")
    assert not report.passed and report.error is not None
    assert report.error.kind == "unreachable" and "RL" in report.error.message
    assert report.reference is None


def test_sandbox_errors_come_back_in_the_report():
    report = check_program("import os\n" + program(), "go2")
    assert not report.passed and report.error.kind == "forbidden_import"
    assert report.to_dict()["error"]["kind"] == "forbidden_import"
    assert "FAILED to execute" in report.summary()


@pytest.mark.parametrize("config", list(CONFIGS))
def test_configurations_select_tests(config):
    report = check_program(program(extra="feet[:, 2] -= 0.05"), "go2", config=config)
    assert tuple(report.tests) == CONFIGS[config]
    assert report.passed == (config in ("C0", "C1", "C2", "C3"))


def test_c5_runs_extra_tests_and_survives_broken_ones():
    from reference_gen.validation.report import TestResult

    def forward(ref):
        dx = float(ref.base_pos[-1, 0] - ref.base_pos[0, 0])
        return TestResult(dx, dx > 0.1, f"travelled {dx:.2f} m")

    def broken(ref):
        raise RuntimeError("oops")

    report = check_program(
        program(), "go2", config="C5", extra_tests={"forward": forward, "broken": broken}
    )
    assert (
        not report.tests["forward"].passed and "travelled 0.00 m" in report.tests["forward"].message
    )
    assert "raised RuntimeError: oops" in report.tests["broken"].message
    assert not report.passed


def test_unknown_config_is_rejected():
    ref = check_program(program(), "go2").reference
    with pytest.raises(ValueError, match="unknown unit-test configuration 'C9'"):
        run_unit_tests(ref, "C9")


def test_timings_reported():
    report = check_program(program(), "go2")
    for stage in ("sandbox", "ik", "fk", "unit_tests", "total"):
        assert report.timings_ms[stage] >= 0.0
