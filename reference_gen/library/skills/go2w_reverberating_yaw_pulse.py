"""Go2-W Reverberating Yaw Pulse: a yaw "strike" that rings down like a damped oscillator.

Skill (paper): "an oscillatory motion with a decreasing amplitude envelope that mimics physical
damping. Phase controls the amplitude decay and pulse frequency, giving an accelerating-
decelerating rhythm visually distinct from constant-rate spinning".

The robot stays on the spot on all four wheels and twists back and forth about the vertical
axis by skid steering (left and right wheels rolling in opposite directions):

    yaw(t) = A0 * envelope(t) * sin(theta(t))

* envelope: a quick onset (the strike, ~0.06 s), then an exponential decay with time constant
  TAU (the damping), tapered to exactly zero at the end so the robot comes to rest facing
  forward;
* theta: the oscillation phase, whose frequency rises from F_START to F_PEAK in the middle of
  the motion and falls back (the accelerating-decelerating rhythm).

Not CYCLIC: a decaying oscillation has no steady state; one pulse rings down and the motion
ends at rest, facing its start heading (the environment plays it once per episode).

Wheel speeds: each wheel's absolute spin about its axle is (speed of its contact point along
its heading) / radius, computed from the program's own kinematics by a central difference; the
sideways component is the unavoidable scrub of skid steering. The wheel joint turns relative to
the calf, which pitches a little as the body dips, so the joint rate is that rolling rate minus
the calf's pitch rate (from a planar two-link leg solution). Sign (checked in MuJoCo with the
Go2-W model): a POSITIVE wheel velocity, about the wheel's +y axis, rolls the robot FORWARD.
"""

import math

import numpy as np

DURATION = 3.0  # s
CYCLIC = False
AERIAL = False

A0 = 0.6  # rad, amplitude scale of the first swing (~30 deg)
ONSET = 0.06  # s, rise time of the strike
TAU = 0.9  # s, decay time constant of the envelope
TAPER = 0.4  # s, final fade to exactly zero
F_START, F_PEAK = 1.2, 2.2  # Hz, oscillation frequency at the ends and in the middle

BASE_HEIGHT = 0.40  # m
DIP = 0.015  # m, the body sinks a little with each swing (it is loaded hardest at the turns)
WHEEL_RADIUS = 0.086
WHEEL_OFFSET = 0.0508  # contact patch outboard of the axle point, m
FEET = np.array([[0.19, 0.142], [0.19, -0.142], [-0.19, 0.142], [-0.19, -0.142]])  # base frame
HIP_X = 0.1934  # |x| of the hip (and thigh) joints in the base frame; FEET are under them in y
THIGH, CALF = 0.213, 0.2264  # thigh joint -> knee, knee -> wheel axle, m
SIDE_Y = (1.0, -1.0, 1.0, -1.0)


def smooth(u):
    """Quintic ease 0 -> 1 on [0, 1] with zero slope and curvature at both ends; clamped."""
    u = min(max(u, 0.0), 1.0)
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


def envelope(t):
    """Strike, exponential ring-down, final taper to zero."""
    onset = 1.0 - math.exp(-max(t, 0.0) / ONSET)
    decay = math.exp(-max(t, 0.0) / TAU)
    taper = 1.0 - smooth((t - (DURATION - TAPER)) / TAPER)
    return onset * decay * taper


def theta(t):
    """Oscillation phase, 2 pi x the integral of the frequency f(t) = F_START + (F_PEAK -
    F_START) sin(pi t / DURATION), which rises to F_PEAK mid-motion and falls back."""
    t = min(max(t, 0.0), DURATION)
    span = F_PEAK - F_START
    cycles = F_START * t + span * DURATION / math.pi * (1.0 - math.cos(math.pi * t / DURATION))
    return 2.0 * math.pi * cycles


def yaw_at(t):
    return A0 * envelope(t) * math.sin(theta(t))


def base_position(phi):
    """On the spot; the body dips slightly at every turn-around of the swing."""
    t = phi * DURATION
    return (0.0, 0.0, BASE_HEIGHT - DIP * envelope(t) * math.sin(theta(t)) ** 2)


def base_orientation(phi):
    return (0.0, 0.0, yaw_at(phi * DURATION))


def foot_positions(phi):
    """Wheels fixed under the hips in the base frame (the whole robot turns on them)."""
    z = WHEEL_RADIUS - base_position(phi)[2]
    return np.array([[fx, fy, z] for fx, fy in FEET])


def contact_point(leg, phi):
    """World (x, y) of a wheel's contact patch centre."""
    yaw = base_orientation(phi)[2]
    px, py = FEET[leg, 0], FEET[leg, 1] + SIDE_Y[leg] * WHEEL_OFFSET
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([c * px - s * py, s * px + c * py])


def calf_pitch(leg, phi):
    """World pitch of a calf (thigh + knee angle; level torso, zero abduction), rad: the planar
    two-link solution with the knee bent backwards."""
    dx = FEET[leg, 0] - math.copysign(HIP_X, FEET[leg, 0])
    dz = foot_positions(phi)[leg, 2]
    dist = math.hypot(dx, dz)
    cos_knee = (dist * dist - THIGH * THIGH - CALF * CALF) / (2.0 * THIGH * CALF)
    knee = -math.acos(min(max(cos_knee, -1.0), 1.0))
    thigh = math.atan2(-dx, -dz) - math.atan2(CALF * math.sin(knee), THIGH + CALF * math.cos(knee))
    return thigh + knee


def wheel_velocities(phi):
    """Each wheel: its contact point's speed along the wheel's heading / radius, minus its
    calf's pitch rate (the joint turns relative to the calf)."""
    h = 1e-4
    yaw = base_orientation(phi)[2]
    heading = np.array([math.cos(yaw), math.sin(yaw)])
    out = []
    for leg in range(4):
        v = (contact_point(leg, phi + h) - contact_point(leg, phi - h)) / (2 * h * DURATION)
        pitch_rate = (calf_pitch(leg, phi + h) - calf_pitch(leg, phi - h)) / (2 * h * DURATION)
        out.append(float(v @ heading) / WHEEL_RADIUS - pitch_rate)
    return np.array(out)
