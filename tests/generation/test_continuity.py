"""The executor's structural checks: a cyclic motion closes, no frame jumps, and a program
defines only what its robot uses. Every configuration refuses what they refuse."""

from __future__ import annotations

import math

import pytest

from mimic_envs.robots import load as load_robot
from reference_gen import check_program
from reference_gen.agents import requests as agents
from reference_gen.validation.continuity import CLOSURE_TOLERANCE, JUMP_BOUNDS
from reference_gen.validation.settings import CONFIGS

HEADER = """
import math
import numpy as np

DURATION = 2.0
CYCLIC = {cyclic}
AERIAL = False
FOOT_R = 0.022
XY = np.array([[0.1934, 0.142], [0.1934, -0.142], [-0.1934, 0.142], [-0.1934, -0.142]])
"""

# A squat that goes down and never comes back up: base z 0.28 at phi=0, 0.22 at phi=1.
SQUAT_DOWN = """
def base_position(phi):
    return (0.0, 0.0, 0.28 - 0.06 * (0.5 - 0.5 * math.cos(math.pi * phi)))

def base_orientation(phi):
    return (0.0, 0.0, 0.0)

def foot_positions(phi):
    z = base_position(phi)[2]
    return [[p[0], p[1], FOOT_R - z] for p in XY]
"""

# Walks forward and sideways while turning: x, y and yaw advance, the pose repeats.
ADVANCING = """
def base_position(phi):
    return (0.3 * phi, 0.1 * phi, 0.28)

def base_orientation(phi):
    return (0.0, 0.0, 0.4 * phi)

def foot_positions(phi):
    return [[p[0], p[1], FOOT_R - 0.28] for p in XY]
"""

# Spins once in place with the yaw written wrapped to (-pi, pi]: one frame jumps from +pi to
# -pi in numbers, not in orientation.
WRAPPED_SPIN = """
def base_position(phi):
    return (0.0, 0.0, 0.28)

def base_orientation(phi):
    return (0.0, 0.0, math.atan2(math.sin(2 * math.pi * phi), math.cos(2 * math.pi * phi)))

def foot_positions(phi):
    return [[p[0], p[1], FOOT_R - 0.28] for p in XY]
"""

TELEPORT = """
def base_position(phi):
    return (0.5 if phi > 0.5 else 0.0, 0.0, 0.28)

def base_orientation(phi):
    return (0.0, 0.0, 0.0)

def foot_positions(phi):
    return [[p[0], p[1], FOOT_R - 0.28] for p in XY]
"""

# Fast but smooth: 3 m of travel in 0.5 s (peak 9.4 m/s, under the 10 m/s bound).
FAST_SMOOTH = """
def base_position(phi):
    return (3.0 * (0.5 - 0.5 * math.cos(math.pi * phi)), 0.0, 0.28)

def base_orientation(phi):
    return (0.0, 0.0, 0.0)

def foot_positions(phi):
    return [[p[0], p[1], FOOT_R - 0.28] for p in XY]
"""

JOINT_STEP = """
def base_position(phi):
    return (0.0, 0.0, 0.3)

def base_orientation(phi):
    return (0.0, 0.0, 0.0)

def joint_positions(phi):
    q = [0.0, 0.9, -1.8] * 4
    q[5] = -1.2 if phi > 0.3 else -1.8
    return q
"""

WHEELS = """
def wheel_velocities(phi):
    return [0.0, 0.0, 0.0, 0.0]
"""

JOINTS_TOO = """
def joint_positions(phi):
    return [0.0, 0.9, -1.8] * 4
"""


# A handstand (pitch PITCH_0 at phi=0, PITCH_1 at phi=1) turning 0.5 rad about world z per
# cycle; at pitch +-90 deg the base x axis is vertical and has no heading.
HANDSTAND_TURN = """
def base_position(phi):
    return (0.0, 0.0, 0.45)

def base_orientation(phi):
    return (0.0, PITCH_0 + (PITCH_1 - PITCH_0) * (0.5 - 0.5 * math.cos(math.pi * phi)), 0.5 * phi)

def joint_positions(phi):
    return [0.0, 1.2, -1.5] * 4
"""


def handstand(pitch_0: float, pitch_1: float | None = None) -> str:
    pitch_1 = pitch_0 if pitch_1 is None else pitch_1
    body = HANDSTAND_TURN.replace("PITCH_0", repr(pitch_0)).replace("PITCH_1", repr(pitch_1))
    return program(body)


def program(body: str, cyclic: bool = True, duration: float = 2.0) -> str:
    head = HEADER.format(cyclic=cyclic).replace("DURATION = 2.0", f"DURATION = {duration}")
    return head + body


@pytest.mark.parametrize("config", list(CONFIGS))
def test_a_cyclic_motion_that_does_not_close_is_refused_under_every_configuration(config):
    report = check_program(program(SQUAT_DOWN), "go2", config=config)
    assert not report.passed and report.reference is None
    err = report.error
    assert err is not None and err.kind == "not_closed", report.summary()
    assert "\n" not in err.message
    assert "at phi=1" in err.message and "at phi=0" in err.message
    assert "make phi=1 repeat phi=0" in err.message and "set CYCLIC=False" in err.message


def test_the_closure_message_names_the_worst_field_and_both_values():
    # the calf moves 0.33 rad (6.7 x its 0.05 rad tolerance), the base 6 cm (6 x 1 cm)
    message = check_program(program(SQUAT_DOWN), "go2").error.message
    assert "FL_calf_joint is -2.184 rad at phi=1, -1.850 rad at phi=0" in message
    assert "(tolerance 2.9 deg)" in message


def test_the_same_motion_declared_non_cyclic_passes():
    report = check_program(program(SQUAT_DOWN, cyclic=False), "go2")
    assert report.error is None and report.passed, report.summary()


def test_a_cycle_may_advance_x_y_and_yaw():
    report = check_program(program(ADVANCING), "go2")
    assert report.error is None, report.error
    offset, dyaw = report.reference.cycle_offset
    assert offset[:2] == pytest.approx([0.3, 0.1]) and dyaw == pytest.approx(0.4)


@pytest.mark.parametrize("pitch", [math.pi / 2, -math.pi / 2, 1.55])
def test_a_handstand_turning_about_z_closes_at_any_pitch(pitch):
    report = check_program(handstand(pitch), "go2w", config="C0")
    assert report.error is None, report.error
    assert report.reference.cycle_offset[1] == pytest.approx(0.5, abs=1e-9)


def test_a_tilt_change_at_pitch_90_is_still_refused_and_says_by_how_much():
    err = check_program(handstand(math.pi / 2, math.pi / 2 - 0.2), "go2w", config="C0").error
    assert err is not None and err.kind == "not_closed"
    assert "the base tilt differs by 11.5 deg (turns about z aside), roll / pitch " in err.message
    assert "+0.0 / +78.5 deg at phi=1, +0.0 / +90.0 deg at phi=0" in err.message


def test_a_wrapped_yaw_is_neither_a_jump_nor_an_open_cycle():
    report = check_program(program(WRAPPED_SPIN), "go2")
    assert report.error is None, report.error


def test_a_teleport_is_a_discontinuity_naming_the_field_frames_and_size():
    for config in ("C0", "C4"):
        err = check_program(program(TELEPORT, cyclic=False), "go2", config=config).error
        assert err is not None and err.kind == "discontinuity"
        assert err.function == "base_position"
        assert "between frames 74 and 75" in err.message
        assert "the base moves 0.500 m in one frame" in err.message
        assert f"bound {JUMP_BOUNDS['base_speed']:.0f} m/s" in err.message


def test_fast_smooth_motion_is_not_a_jump():
    report = check_program(program(FAST_SMOOTH, cyclic=False, duration=0.5), "go2")
    assert report.error is None, report.error
    speed = abs(report.reference.base_lin_vel[:, 0]).max()
    assert 8.0 < speed < JUMP_BOUNDS["base_speed"]


def test_a_joint_that_jumps_is_named():
    err = check_program(program(JOINT_STEP, cyclic=False), "go2").error
    assert err is not None and err.kind == "discontinuity"
    assert "FR_calf_joint moves 0.600 rad in one frame" in err.message


def test_wheel_velocities_on_go2_lead_with_removing_them():
    # `mimic generate --robot go2` feeds this to the diagnosis agent, whose only fix is the
    # removal; the robot flag is for a person running `mimic check`, so it comes second
    report = check_program(program(ADVANCING + WHEELS), "go2")
    assert report.error is not None and report.error.kind == "wrong_robot"
    message = report.error.message
    assert "go2 has no wheels: remove wheel_velocities (" in message
    assert message.index("remove wheel_velocities") < message.index("--robot go2w")
    assert "`mimic check PROGRAM --robot go2w`" in message
    assert "\n" not in message


def test_both_leg_definitions_are_refused():
    report = check_program(program(ADVANCING + JOINTS_TOO), "go2")
    assert report.error is not None and report.error.kind == "ambiguous_legs"
    assert "define only one of them" in report.error.message


def test_the_tolerances_are_those_the_prompt_states():
    contract = " ".join(agents.coder_request("trot", load_robot("go2"), plan="plan").system.split())
    jump = (
        f"(a base faster than {JUMP_BOUNDS['base_speed']:g} m/s, a joint faster than "
        f"{JUMP_BOUNDS['joint_factor']:g} x its velocity limit) is refused with a "
        "`discontinuity` error"
    )
    assert jump in contract
    closure = (
        f"differs from phi = 0 (x, y and yaw aside) by more than "
        f"{CLOSURE_TOLERANCE['height'] * 100:g} cm or "
        f"{math.degrees(CLOSURE_TOLERANCE['angle']):.1f} deg with a `not_closed` error"
    )
    assert closure in contract
