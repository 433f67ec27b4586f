"""Go2-W Wheelie Roll: rolling forward at 0.5 m/s on the front wheels, rear legs raised.

Skill (paper, hardware result): "rolling forward at 0.5 m/s on the front wheels while the rear
legs are raised and the torso is parallel to the ground".

Balancing on two wheels with a level torso means the centre of mass must sit over the front
wheel contacts. The front hips are 0.19 m ahead of the base origin, so the front legs reach
down AND BACK, putting the front axles just behind the base origin, under the centre of mass;
the rear legs fold up and back, their wheels well clear of the ground. The torso keeps pitch 0.

Rolling without slipping: the front axles move with the base (fixed in the base frame) and the
front wheels spin at omega = v / r. Sign (checked in MuJoCo with the Go2-W model): a POSITIVE
wheel velocity, about the wheel's +y axis (the robot's left), rolls the robot FORWARD (+x).
CYCLIC: the steady roll repeats; a slight height bob of the torso, absorbed by the front knees,
is the only thing that changes within a cycle.
"""

import math

import numpy as np

DURATION = 2.0  # s
CYCLIC = True
AERIAL = False

SPEED = 0.5  # m/s forward (paper: 0.5 m/s)
WHEEL_RADIUS = 0.086  # m
WHEEL_SPEED = SPEED / WHEEL_RADIUS  # rad/s (5.81), positive rolls forward

BASE_HEIGHT = 0.36  # m, torso level at this height
BOB = 0.008  # m, gentle vertical bob (two per cycle)
# Front axles relative to the base origin in the base (= world, the torso is level) frame:
# 0.25 m behind the front hips, i.e. under the centre of mass.
FRONT_FEET = np.array([[-0.06, 0.142], [-0.06, -0.142]])
# Rear legs raised: folded up and back, fixed in the base frame (wheels ~0.2 m off the ground).
REAR_FEET = np.array([[-0.36, 0.142, -0.07], [-0.36, -0.142, -0.07]])


def base_position(phi):
    """Constant forward speed, level, a small bob."""
    x = SPEED * DURATION * phi
    z = BASE_HEIGHT + BOB * math.sin(4.0 * math.pi * phi)
    return (x, 0.0, z)


def base_orientation(phi):
    """Torso parallel to the ground, heading straight."""
    return (0.0, 0.0, 0.0)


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


def foot_positions(phi):
    """Front axles on the ground rolling with the base; rear legs raised."""
    bx, by, _ = base_position(phi)
    front = [world_to_base((bx + fx, by + fy, WHEEL_RADIUS), phi) for fx, fy in FRONT_FEET]
    return np.array([front[0], front[1], REAR_FEET[0], REAR_FEET[1]])


def wheel_velocities(phi):
    """Front wheels roll at the ground speed; the raised rear wheels are still."""
    return np.array([WHEEL_SPEED, WHEEL_SPEED, 0.0, 0.0])
