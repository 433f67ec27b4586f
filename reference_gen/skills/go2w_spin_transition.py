"""Go2-W Spin Transition: one full 360 deg turn in place on the wheels, between two stances.

Skill: "the wheeled quadruped rolls its wheels in under its body into a low, compact spinning
stance, spins one full turn on the spot, and rolls back out into its standing stance".

Why the compact stance: the wheels cannot steer, so turning on the spot is skid steering: the
left and right wheels roll in opposite directions, and each wheel also scrubs sideways at
(yaw rate) x (its distance ahead of or behind the centre). Rolling the front and rear wheels
towards each other before the spin shortens that lever arm and the scrub; lowering the body
widens the support relative to the centre of mass. Both stance changes happen by ROLLING the
wheels along the body axis (no wheel is lifted or dragged sideways), partly overlapping the
start and the end of the spin.

Wheel speeds: a wheel on the ground turns at (speed of its contact point along its rolling
direction) / radius. The program computes that speed from its own kinematics (a central
difference of the contact point's world position), so it stays consistent with the base and
foot motion however they are changed. Sign (checked in MuJoCo with the Go2-W model): a
POSITIVE wheel velocity, about the wheel's +y axis, rolls the robot FORWARD (+x). Spinning to
the left (positive yaw), the left wheels therefore run backwards (negative) and the right wheels
forwards.

Not cyclic: the robot ends where it started, facing the same way after one full turn.
"""

import math

import numpy as np

DURATION = 3.0  # s
CYCLIC = False
AERIAL = False

WHEEL_RADIUS = 0.086
WHEEL_OFFSET = 0.0508  # the wheel's contact patch sits this far outboard of the axle point, m

Z_STAND, Z_SPIN = 0.40, 0.35  # base height in the two stances, m
X_STAND, X_SPIN = 0.19, 0.12  # |x| of the wheels in the base frame in the two stances, m
FOOT_Y = 0.142  # |y| of the wheel axle points (zero hip abduction)
SIDE_X = (1.0, 1.0, -1.0, -1.0)  # FL FR RL RR: front or rear
SIDE_Y = (1.0, -1.0, 1.0, -1.0)  # left or right

TUCK_IN = (0.3, 0.9)  # s: rolling into the spinning stance
SPIN = (0.6, 2.4)  # s: the turn (peak yaw rate ~6.5 rad/s)
TUCK_OUT = (2.1, 2.7)  # s: rolling back out


def smooth(u):
    """Quintic ease 0 -> 1 on [0, 1] with zero slope and curvature at both ends; clamped."""
    u = min(max(u, 0.0), 1.0)
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


def stance(t):
    """0 = standing stance, 1 = compact spinning stance."""
    into = smooth((t - TUCK_IN[0]) / (TUCK_IN[1] - TUCK_IN[0]))
    out = smooth((t - TUCK_OUT[0]) / (TUCK_OUT[1] - TUCK_OUT[0]))
    return into * (1.0 - out)


def yaw_at(t):
    """Heading: one full turn to the left, easing in and out."""
    return 2.0 * math.pi * smooth((t - SPIN[0]) / (SPIN[1] - SPIN[0]))


def base_position(phi):
    s = stance(phi * DURATION)
    return (0.0, 0.0, Z_STAND + (Z_SPIN - Z_STAND) * s)


def base_orientation(phi):
    """Level torso; the yaw counts up to 2 pi (consecutive keyframes ~0.1 rad apart)."""
    return (0.0, 0.0, yaw_at(phi * DURATION))


def foot_positions(phi):
    """Wheel axles in the base frame: on the ground, rolled in for the spin."""
    t = phi * DURATION
    s = stance(t)
    x = X_STAND + (X_SPIN - X_STAND) * s
    z = WHEEL_RADIUS - base_position(phi)[2]  # level torso: the axle is one radius up
    return np.array([[SIDE_X[k] * x, SIDE_Y[k] * FOOT_Y, z] for k in range(4)])


def contact_point(leg, phi):
    """World (x, y) of a wheel's contact patch centre on the ground."""
    foot = foot_positions(phi)[leg]
    patch_x, patch_y = foot[0], foot[1] + SIDE_Y[leg] * WHEEL_OFFSET
    yaw = base_orientation(phi)[2]
    bx, by, _ = base_position(phi)
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([bx + c * patch_x - s * patch_y, by + s * patch_x + c * patch_y])


def wheel_velocities(phi):
    """Each wheel rolls at its contact point's speed along the wheel's heading / radius."""
    h = 1e-4
    yaw = base_orientation(phi)[2]
    heading = np.array([math.cos(yaw), math.sin(yaw)])
    out = []
    for leg in range(4):
        v = (contact_point(leg, phi + h) - contact_point(leg, phi - h)) / (2 * h * DURATION)
        out.append(float(v @ heading) / WHEEL_RADIUS)
    return np.array(out)
