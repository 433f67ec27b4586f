"""What the checks beyond the paper say when they fail or warn: a slide's fastest frame, the
cause of an outside force, the scrub a turning Go2-W is allowed."""

from __future__ import annotations

from reference_gen import check_program

GO2 = """
import math
import numpy as np
DURATION = 2.0
CYCLIC = False
AERIAL = False
XY = np.array([[0.1934, 0.142], [0.1934, -0.142], [-0.1934, 0.142], [-0.1934, -0.142]])
"""

# The base glides 0.3 m forward and the feet, fixed under it, drag along the ground.
DRAG = (
    GO2
    + """
def base_position(phi):
    return (0.3 * (0.5 - 0.5 * math.cos(math.pi * phi)), 0.0, 0.28)
def base_orientation(phi):
    return (0.0, 0.0, 0.0)
def foot_positions(phi):
    return [[p[0], p[1], 0.022 - 0.28] for p in XY]
"""
)

# 40 bounces in 2 s on planted feet: far more than planted feet can push.
BOUNCE = (
    GO2
    + """
def base_position(phi):
    return (0.0, 0.0, 0.28 - 0.08 * (0.5 - 0.5 * math.cos(2 * math.pi * 40 * phi)))
def base_orientation(phi):
    return (0.0, 0.0, 0.0)
def foot_positions(phi):
    z = base_position(phi)[2]
    return [[p[0], p[1], 0.022 - z] for p in XY]
"""
)

# Hangs 10 cm above the ground, feet dangling: the whole weight from outside, in flight.
HOVER = (
    GO2.replace("AERIAL = False", "AERIAL = True")
    + """
def base_position(phi):
    return (0.0, 0.0, 0.40)
def base_orientation(phi):
    return (0.0, 0.0, 0.0)
def foot_positions(phi):
    return [[p[0], p[1], -0.27] for p in XY]
"""
)

GO2W = """
import math
import numpy as np
DURATION = 2.0
CYCLIC = False
AERIAL = False
Z = 0.395
XY = np.array([[0.1934, 0.142], [0.1934, -0.142], [-0.1934, 0.142], [-0.1934, -0.142]])
def foot_positions(phi):
    return [[p[0], p[1], 0.086 - Z] for p in XY]
"""

# Rolls forward 2 m with its wheels locked: they skid, so none is planted.
LOCKED = (
    GO2W
    + """
def base_position(phi):
    return (2.0 * phi, 0.0, Z)
def base_orientation(phi):
    return (0.0, 0.0, 0.0)
def wheel_velocities(phi):
    return [0.0, 0.0, 0.0, 0.0]
"""
)

# Glides 0.8 m to the left on its wheels without turning.
SIDESLIDE = (
    GO2W
    + """
def base_position(phi):
    return (0.0, 0.8 * (0.5 - 0.5 * math.cos(math.pi * phi)), Z)
def base_orientation(phi):
    return (0.0, 0.0, 0.0)
"""
)

# Turns half a circle in place on four rolling wheels: skid-steer scrub only.
SPIN = (
    GO2W
    + """
def base_position(phi):
    return (0.0, 0.0, Z)
def base_orientation(phi):
    return (0.0, 0.0, math.pi * (0.5 - 0.5 * math.cos(math.pi * phi)))
"""
)


def test_a_failing_slide_names_its_fastest_frame():
    t = check_program(DRAG, "go2", config="C7").tests["foot_slip"]
    assert not t.passed
    assert "FL slides 30.0 cm at frames 0-149 (peak 3.2 mm/frame at frame 74)" in t.message


def test_an_outside_force_on_planted_feet_is_not_called_a_flight():
    t = check_program(BOUNCE, "go2", config="C7").tests["dynamic_plausibility"]
    assert not t.passed
    assert "over 0.35 x its weight at frames 3-4, 7-8" in t.message
    assert "where the end effectors in contact cannot supply it" in t.message
    assert "ballistic" not in t.message


def test_hovering_is_a_flight_that_is_not_ballistic():
    t = check_program(HOVER, "go2", config="C7").tests["dynamic_plausibility"]
    assert not t.passed
    assert "over 0.35 x its weight at frames 0-149, in flight" in t.message
    assert "where the base must follow a ballistic path" in t.message


def test_skidding_wheels_carry_nothing():
    t = check_program(LOCKED, "go2w", config="C7").tests["dynamic_plausibility"]
    assert not t.passed
    assert "end effectors are at the ground but none is planted" in t.message
    assert "ballistic" not in t.message


def test_go2w_sideways_slide_is_measured_beyond_the_turning_scrub():
    slide = check_program(SIDESLIDE, "go2w", config="C7").tests["foot_slip"]
    assert slide.details["worst_slide_m"] > 0.79  # the whole 0.8 m glide
    assert not slide.passed
    assert "FL slides 80.0 cm at frames 0-" in slide.message
    spin = check_program(SPIN, "go2w", config="C7")
    assert spin.passed, spin.summary()
    # each wheel 0.19 m ahead of or behind the base scrubs ~0.3 m sideways: all explained
    assert spin.tests["foot_slip"].details["worst_slide_m"] < 0.002
