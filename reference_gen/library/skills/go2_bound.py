"""Go2 Bound: front pair together, then rear pair together, then a brief flight, at 1.0 m/s.

Skill: "the front legs push off together, followed by the rear legs, producing a brief aerial
phase and a pronounced vertical oscillation under forward propulsion". One gait cycle per
DURATION; CYCLIC.

Gait timing (fractions of the cycle):

    front pair (FL, FR) stance  0.00 .. 0.32   (lands first, nose slightly down)
    rear pair  (RL, RR) stance  0.30 .. 0.70   (lands, then pushes off, nose up)
    flight (no foot down)       0.70 .. 1.00   (0.12 s of free fall)

Physics the reference respects:

* Flight is ballistic: the base height follows z(t) = z0 + v0 t - g t^2 / 2 with g = 9.81 and
  the take-off speed v0 = g * T_flight / 2 that lands it back at z0 after T_flight; the pitch
  turns at a constant rate in the air (no torque acts on a body in free fall).
* In stance the height and pitch curves join the flight ones with matching value AND rate, so
  the vertical speed reverses smoothly (the legs decelerate the fall and push off again).
* Stance feet do not slide: each foot is planned in the world frame (a fixed foothold in
  stance, a lifted arc while swinging) and expressed in the base frame with the inverse base
  pose, so the feet stay put even though the torso pitches and bobs.
"""

import math

import numpy as np

DURATION = 0.4  # s, one bound cycle
CYCLIC = True
AERIAL = True  # there is a flight phase in every cycle

G = 9.81
SPEED = 1.0  # forward speed, m/s
STRIDE = SPEED * DURATION  # 0.4 m per cycle
SWING_HEIGHT = 0.08  # m
FOOT_RADIUS = 0.022  # Go2 foot sphere radius, m

# Contact timing, in cycles: (touchdown, lift-off) per leg FL, FR, RL, RR.
FRONT = (0.00, 0.32)
REAR = (0.30, 0.70)
TIMING = (FRONT, FRONT, REAR, REAR)
TAKEOFF = REAR[1]  # the last foot leaves the ground here ...
LANDING = 1.0  # ... and the front feet land here (phase 0 of the next cycle)

T_FLIGHT = (LANDING - TAKEOFF) * DURATION  # 0.12 s
T_STANCE = TAKEOFF * DURATION  # 0.28 s with at least one pair down
Z_CONTACT = 0.29  # base height at take-off and touchdown, m
V_TAKEOFF = 0.5 * G * T_FLIGHT  # vertical take-off speed for that flight time, m/s

PITCH_TD = 0.08  # pitch at touchdown (nose down: front feet land first), rad
# In the air the pitch turns at a constant rate from -PITCH_TD (nose up, at take-off) to
# +PITCH_TD (nose down, at touchdown).
PITCH_RATE_AIR = 2.0 * PITCH_TD / T_FLIGHT  # rad/s
# In stance the pitch goes from +PITCH_TD back to -PITCH_TD; a sine term of amplitude
# PITCH_SWAY makes its rate equal the flight rate at both ends.
PITCH_SWAY = (PITCH_RATE_AIR * T_STANCE + 2.0 * PITCH_TD) / (2.0 * math.pi)

# Nominal foot positions under the hips (base frame), FL, FR, RL, RR.
NOMINAL_XY = np.array([[0.1934, 0.142], [0.1934, -0.142], [-0.1934, 0.142], [-0.1934, -0.142]])


def base_position(phi):
    """Forward at constant speed; vertical: stance dip, then a ballistic hop."""
    t = phi * DURATION
    x = SPEED * t
    if t < T_STANCE:
        # z'(0) = -V_TAKEOFF (arriving from the flight), z'(T_STANCE) = +V_TAKEOFF (take-off).
        z = Z_CONTACT - V_TAKEOFF * T_STANCE / math.pi * math.sin(math.pi * t / T_STANCE)
    else:
        tau = t - T_STANCE  # time since take-off
        z = Z_CONTACT + V_TAKEOFF * tau - 0.5 * G * tau * tau
    return (x, 0.0, z)


def base_orientation(phi):
    """Pitch rocks nose-down on the front stance, nose-up at push-off, constant rate in flight."""
    t = phi * DURATION
    if t < T_STANCE:
        u = t / T_STANCE
        pitch = PITCH_TD * (1.0 - 2.0 * u) + PITCH_SWAY * math.sin(2.0 * math.pi * u)
    else:
        pitch = -PITCH_TD + PITCH_RATE_AIR * (t - T_STANCE)
    return (0.0, pitch, 0.0)


def rotation(roll, pitch, yaw):
    """Rotation matrix R = Rz(yaw) Ry(pitch) Rx(roll): base frame -> world frame."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def world_to_base(p_world, phi):
    """Express a world-frame point in the base frame at phase phi (inverse base pose)."""
    r = rotation(*base_orientation(phi))
    return r.T @ (np.asarray(p_world, dtype=float) - np.asarray(base_position(phi)))


def smooth(u):
    """Cosine ease 0 -> 1 with zero slope at both ends."""
    return 0.5 - 0.5 * math.cos(math.pi * u)


def foothold_x(leg, step):
    """World x of a leg's foothold on step ``step``: under its hip in mid-stance."""
    touchdown, liftoff = TIMING[leg]
    mid_stance = step + 0.5 * (touchdown + liftoff)
    return NOMINAL_XY[leg, 0] + STRIDE * mid_stance


def foot_world(leg, phi):
    """World-frame position of one foot centre at phase phi."""
    touchdown, liftoff = TIMING[leg]
    duty = liftoff - touchdown
    since = phi - touchdown
    step = math.floor(since)
    s = since - step
    y = NOMINAL_XY[leg, 1]
    if s < duty:
        return np.array([foothold_x(leg, step), y, FOOT_RADIUS])
    u = (s - duty) / (1.0 - duty)
    x0, x1 = foothold_x(leg, step), foothold_x(leg, step + 1)
    return np.array(
        [x0 + (x1 - x0) * smooth(u), y, FOOT_RADIUS + SWING_HEIGHT * math.sin(math.pi * u)]
    )


def foot_positions(phi):
    """The four feet in the base frame (rows FL, FR, RL, RR)."""
    return np.array([world_to_base(foot_world(leg, phi), phi) for leg in range(4)])
