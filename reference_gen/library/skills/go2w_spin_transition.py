"""Go2-W Spin Transition: spinning in place on four wheels, then on the two front wheels.

Skill (paper, sim-to-real results): "the robot spins in place on all 4 legs and slowly
transitions to spinning on its 2 front legs". Here: the robot spins up on the spot on its four
wheels; still spinning, it shifts its weight forward by rolling the front wheels back under the
centre of mass while the torso lowers a little; then it lifts the rear legs clear of the ground
(the wheelie pose, rear wheels about 20 cm up) and spins on the front wheels to the end, about
1.6 turns in all.

Spinning on the spot is skid steering (the wheels cannot steer): the left and right wheels roll
in opposite directions. On four wheels each wheel also scrubs sideways at (yaw rate) x (its
distance ahead of or behind the turning axis); on the two front wheels alone the axis passes
through the midpoint between them, so they roll without any sideways scrub, like a
differential drive. That midpoint must stand under the centre of mass: the front axles end at
FRONT_X_END in the base frame, where the whole robot's centre of mass is in this pose (measured
with the Go2-W model, level torso, rear legs raised), and the turning axis moves from the base
origin to that point while the weight shifts, so the base circles the fixed world point at
|FRONT_X_END| = 5 cm in the last part.

Wheel speeds: a wheel on the ground rolls without slipping when its ABSOLUTE spin about the
axle is (speed of its contact point along its rolling direction) / radius. The wheel joint
turns relative to the calf, and the calf pitches while the front wheels roll in under the body
(up to 1.6 rad/s here), so the joint rate is that rolling rate minus the calf's pitch rate;
leaving the calf rate out would skid the front wheels by up to 3.7 mm per keyframe. The program
computes both from its own kinematics (central differences of the contact point's world
position and of the calf pitch from a planar two-link leg solution), so they stay consistent
with the base and foot motion however those are changed. Sign (checked in MuJoCo with the
Go2-W model): a POSITIVE wheel velocity, about the wheel's +y axis, rolls the robot FORWARD
(+x). Spinning to the left (positive yaw), the left wheels therefore run backwards (negative)
and the right wheels forwards. The rear wheels spin down to rest as they lift.

Not cyclic: the motion ends spinning on the front wheels.
"""

import math

import numpy as np

DURATION = 4.0  # s
CYCLIC = False
AERIAL = False

WHEEL_RADIUS = 0.086
WHEEL_OFFSET = 0.0508  # the wheel's contact patch sits this far outboard of the axle point, m

YAW_RATE = 3.0  # rad/s once spun up (left turn)
SPIN_UP = (0.2, 1.0)  # s: the yaw rate ramps up from 0
SHIFT = (1.2, 2.3)  # s: front wheels roll back under the centre of mass, torso lowers
LIFT = (2.3, 2.9)  # s: rear legs lift into the wheelie pose

Z_STAND, Z_WHEELIE = 0.40, 0.36  # base height on four wheels and on the front wheels, m
X_STAND = 0.19  # |x| of the wheel axles in the base frame on four wheels, m
FRONT_X_END = -0.052  # x of the front axles on two wheels: under the centre of mass, m
FOOT_Y = 0.142  # |y| of the wheel axle points: under the thigh joints (zero hip abduction)
HIP_X = 0.1934  # |x| of the hip (and thigh) joints in the base frame, m
THIGH, CALF = 0.213, 0.2264  # thigh joint -> knee, knee -> wheel axle, m
REAR_UP = (-0.36, -0.07)  # (x, z) of the raised rear axles in the base frame, m
SIDE_Y = (1.0, -1.0, 1.0, -1.0)  # FL FR RL RR: left or right


def smooth(u):
    """Quintic ease 0 -> 1 on [0, 1] with zero slope and curvature at both ends; clamped."""
    u = min(max(u, 0.0), 1.0)
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


def progress(t, window):
    """Eased progress 0 -> 1 through a time window (s)."""
    return smooth((t - window[0]) / (window[1] - window[0]))


def yaw_at(t):
    """Heading: the integral of a yaw rate that eases up to YAW_RATE, then stays there."""
    t0, t1 = SPIN_UP
    ramp = t1 - t0
    if t <= t0:
        return 0.0
    if t < t1:
        u = (t - t0) / ramp
        return YAW_RATE * ramp * u**4 * (2.5 + u * (-3.0 + u))  # integral of smooth()
    return YAW_RATE * (0.5 * ramp + (t - t1))


def pivot_x(t):
    """x (base frame) of the vertical turning axis: the base origin, then the front axles."""
    return FRONT_X_END * progress(t, SHIFT)


def base_position(phi):
    """The turning axis stays on the world origin: the base origin is at -R(yaw) (pivot_x, 0)."""
    t = phi * DURATION
    yaw, c = yaw_at(t), pivot_x(t)
    z = Z_STAND + (Z_WHEELIE - Z_STAND) * progress(t, SHIFT)
    return (-c * math.cos(yaw), -c * math.sin(yaw), z)


def base_orientation(phi):
    """Level torso; the yaw counts up past 2 pi (consecutive keyframes ~0.08 rad apart)."""
    return (0.0, 0.0, yaw_at(phi * DURATION))


def foot_positions(phi):
    """Wheel axles in the base frame: front ones rolled back, rear ones lifted."""
    t = phi * DURATION
    ground = WHEEL_RADIUS - base_position(phi)[2]  # level torso: the axle is one radius up
    front_x = X_STAND + (FRONT_X_END - X_STAND) * progress(t, SHIFT)
    u = (t - LIFT[0]) / (LIFT[1] - LIFT[0])
    rise = smooth(1.6 * u)  # up first, then back
    back = smooth(u)
    rear_x = -X_STAND + (REAR_UP[0] + X_STAND) * back
    rear_z = ground + (REAR_UP[1] - ground) * rise
    return np.array(
        [
            [front_x, FOOT_Y, ground],
            [front_x, -FOOT_Y, ground],
            [rear_x, FOOT_Y, rear_z],
            [rear_x, -FOOT_Y, rear_z],
        ]
    )


def contact_point(leg, phi):
    """World (x, y) of a wheel's contact patch centre (level torso: under the patch)."""
    foot = foot_positions(phi)[leg]
    patch_x, patch_y = foot[0], foot[1] + SIDE_Y[leg] * WHEEL_OFFSET
    yaw = base_orientation(phi)[2]
    bx, by, _ = base_position(phi)
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([bx + c * patch_x - s * patch_y, by + s * patch_x + c * patch_y])


def calf_pitch(leg, phi):
    """World pitch of a calf (thigh + knee angle; level torso, zero abduction), rad: the planar
    two-link solution with the knee bent backwards."""
    foot = foot_positions(phi)[leg]
    dx = foot[0] - (HIP_X if leg < 2 else -HIP_X)
    dz = foot[2]
    dist = math.hypot(dx, dz)
    cos_knee = (dist * dist - THIGH * THIGH - CALF * CALF) / (2.0 * THIGH * CALF)
    knee = -math.acos(min(max(cos_knee, -1.0), 1.0))
    thigh = math.atan2(-dx, -dz) - math.atan2(CALF * math.sin(knee), THIGH + CALF * math.cos(knee))
    return thigh + knee


def wheel_velocities(phi):
    """Each wheel on the ground: its contact point's speed along the wheel's heading / radius,
    minus its calf's pitch rate (the joint turns relative to the calf); the rear wheels spin
    down to rest while they lift."""
    h = 1e-4
    yaw = base_orientation(phi)[2]
    heading = np.array([math.cos(yaw), math.sin(yaw)])
    on_ground = 1.0 - progress(phi * DURATION, LIFT)
    out = []
    for leg in range(4):
        v = (contact_point(leg, phi + h) - contact_point(leg, phi - h)) / (2 * h * DURATION)
        pitch_rate = (calf_pitch(leg, phi + h) - calf_pitch(leg, phi - h)) / (2 * h * DURATION)
        rate = float(v @ heading) / WHEEL_RADIUS - pitch_rate
        out.append(rate if leg < 2 else rate * on_ground)
    return np.array(out)
