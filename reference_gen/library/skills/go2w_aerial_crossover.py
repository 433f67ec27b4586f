"""Go2-W Aerial Crossover: carving forward on the wheels, diagonal pairs crossing over in the air.

Skill (paper): "while carving forward on its wheels, the robot lifts alternating diagonal leg
pairs off the ground, executing rapid mid-air crossover motions".

* Carving: the base rolls forward at 1.0 m/s along a gentle S-curve (one left and one right
  carve per cycle), heading along the path tangent and banking into each turn as a skater
  does (roll = -atan(lateral acceleration / g): into a left turn, the left side goes down).
* Crossover: twice per cycle one diagonal pair (FL+RR, then FR+RL) lifts off while the other
  pair keeps rolling; the lifted feet swing across the body's midline (a left foot to the
  right of it, a right foot to the left) and back, and set down again in stride.
* Rolling without slipping: every wheel's axle rides along with the base at its stance spot (fixed
  in the base frame, on the ground). The program leaves ``wheel_velocities`` out, so the executor
  spins every grounded wheel at the rate that makes its contact point roll without slipping along
  its rolling direction (axle speed and calf rotation included); lifted wheels are still. The wheels
  cannot steer, so in the carves the wheels also scrub sideways a little (skid steering), as the
  real robot does.
* Wheel sign (checked in MuJoCo with the Go2-W model): a POSITIVE wheel velocity, about the
  wheel's +y axis, rolls the robot FORWARD (+x).

CYCLIC: the S-curve, the heading and the lifts repeat every cycle.
"""

import math

import numpy as np

DURATION = 2.4  # s, one S-curve
CYCLIC = True
AERIAL = False  # a diagonal pair is always on the ground

G = 9.81
SPEED = 1.0  # m/s forward
WEAVE = 0.10  # m, lateral amplitude of the S-curve
BASE_HEIGHT = 0.39
WHEEL_RADIUS = 0.086

STANCE = np.array([[0.19, 0.142], [0.19, -0.142], [-0.19, 0.142], [-0.19, -0.142]])
SIDE_Y = (1.0, -1.0, 1.0, -1.0)
# Lift windows (phase) per leg: FL+RR first, then FR+RL.
LIFT = ((0.08, 0.26), (0.58, 0.76), (0.58, 0.76), (0.08, 0.26))
LIFT_HEIGHT = 0.12  # m
CROSS_Y = 0.04  # m past the midline: a left foot swings to y = -CROSS_Y, a right one to +CROSS_Y


def path(phi):
    """Base (x, y) on the S-curve and its first and second derivatives w.r.t. time."""
    w = 2.0 * math.pi / DURATION  # rad/s
    t = phi * DURATION
    x, y = SPEED * t, WEAVE * math.sin(w * t)
    dx, dy = SPEED, WEAVE * w * math.cos(w * t)
    ddx, ddy = 0.0, -WEAVE * w * w * math.sin(w * t)
    return (x, y), (dx, dy), (ddx, ddy)


def base_position(phi):
    (x, y), _, _ = path(phi)
    return (x, y, BASE_HEIGHT)


def base_orientation(phi):
    """Heading along the path tangent, banked into the turn."""
    _, (dx, dy), (ddx, ddy) = path(phi)
    yaw = math.atan2(dy, dx)
    speed = math.hypot(dx, dy)
    lateral_acc = (dx * ddy - dy * ddx) / speed  # positive = turning left
    return (-math.atan2(lateral_acc, G), 0.0, yaw)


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


def rolling_spot(leg, phi):
    """World point where a wheel rolls: its stance spot carried along by the heading (the
    wheel axle on the ground)."""
    (x, y), _, _ = path(phi)
    yaw = base_orientation(phi)[2]
    sx = STANCE[leg, 0]
    sy = STANCE[leg, 1]
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([x + c * sx - s * sy, y + s * sx + c * sy, WHEEL_RADIUS])


def bump(u):
    """0 -> 1 -> 0 over [0, 1] with zero slope at both ends (sin^2)."""
    return math.sin(math.pi * min(max(u, 0.0), 1.0)) ** 2


def foot_positions(phi):
    feet = []
    for leg in range(4):
        foot = world_to_base(rolling_spot(leg, phi), phi)
        start, end = LIFT[leg]
        if start < phi < end:  # in the air: lift, swing across the midline and back
            u = (phi - start) / (end - start)
            foot = foot + np.array([0.0, 0.0, LIFT_HEIGHT * math.sin(math.pi * u)])
            target_y = -SIDE_Y[leg] * CROSS_Y
            foot[1] = foot[1] + (target_y - foot[1]) * bump(u)
        feet.append(foot)
    return np.array(feet)
