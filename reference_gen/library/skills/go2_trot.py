"""Go2 Trot: a symmetric diagonal gait at 0.6 m/s.

Skill: "the quadruped trots forward, alternating the diagonal leg pairs FL+RR and FR+RL, with a
steady torso". One call of this program covers one gait cycle (DURATION seconds); the skill is
CYCLIC, so the environment loops it and carries the base offset forward each cycle.

The trajectory-program contract, as used here (phase ``phi`` runs from 0 to 1 over DURATION):

* ``base_position(phi) -> (x, y, z)``: the base (trunk) origin in the world frame, m;
* ``base_orientation(phi) -> (roll, pitch, yaw)``: rad, composed as R = Rz(yaw) Ry(pitch)
  Rx(roll) (positive pitch = nose down);
* ``foot_positions(phi) -> 4 x 3``: the feet FL, FR, RL, RR in the BASE frame, m (the foot
  point is the foot-sphere centre; the executor turns them into joint angles with exact IK);
* the constants DURATION (s), CYCLIC and AERIAL.

How the feet are made to stay put on the ground: every foot is planned in the WORLD frame
(a fixed foothold while it is in stance, a lifted arc from one foothold to the next while it
swings) and then expressed in the base frame with the inverse base pose,
``p_base = R(base)^T (p_world - base_position)``. A stance foot therefore does not slide,
whatever the torso does.
"""

import math

import numpy as np

DURATION = 0.5  # s, one gait cycle (2 Hz stepping)
CYCLIC = True
AERIAL = False  # a trot always has feet on the ground

SPEED = 0.6  # forward speed, m/s
STRIDE = SPEED * DURATION  # distance the base travels per cycle, m (0.3)
DUTY = 0.5  # fraction of the cycle each foot is on the ground
BASE_HEIGHT = 0.28  # m (the kinematic standing height is 0.288)
BOB = 0.006  # vertical torso oscillation, m (twice per cycle: once per diagonal stance)
SWING_HEIGHT = 0.09  # foot lift at mid-swing, m
FOOT_RADIUS = 0.022  # Go2 foot sphere: its centre is this high when the foot touches ground

# Nominal foot positions under the hips (base frame, x forward, y left), FL, FR, RL, RR.
NOMINAL_XY = np.array([[0.1934, 0.142], [0.1934, -0.142], [-0.1934, 0.142], [-0.1934, -0.142]])
# Phase at which each foot touches down: FL+RR at 0, FR+RL half a cycle later.
TOUCHDOWN = (0.0, 0.5, 0.5, 0.0)


def base_position(phi):
    """Constant forward speed, a small dip in the middle of each diagonal stance."""
    x = STRIDE * phi
    z = BASE_HEIGHT + BOB * math.cos(4.0 * math.pi * phi)  # lowest at phi = 0.25, 0.75
    return (x, 0.0, z)


def base_orientation(phi):
    """A trot keeps the torso level and heading straight."""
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


def smooth(u):
    """Cosine ease 0 -> 1 with zero slope at both ends (the swing's horizontal profile)."""
    return 0.5 - 0.5 * math.cos(math.pi * u)


def foothold_x(leg, step):
    """World x of a leg's foothold for its step number ``step`` (0 = first touchdown in this
    cycle): the foot lands half a stance ahead of its hip and leaves half a stance behind it,
    so it is right under the hip in mid-stance."""
    mid_stance = TOUCHDOWN[leg] + step + 0.5 * DUTY  # in cycles
    return NOMINAL_XY[leg, 0] + STRIDE * mid_stance


def foot_world(leg, phi):
    """World-frame position of one foot centre at phase phi."""
    since = phi - TOUCHDOWN[leg]  # cycles since this leg's touchdown in this cycle
    step = math.floor(since)  # which step we are in (-1: the one that started last cycle)
    s = since - step  # phase within the step, 0..1
    y = NOMINAL_XY[leg, 1]
    if s < DUTY:  # stance: fixed foothold on the ground
        return np.array([foothold_x(leg, step), y, FOOT_RADIUS])
    u = (s - DUTY) / (1.0 - DUTY)  # swing progress 0..1
    x0, x1 = foothold_x(leg, step), foothold_x(leg, step + 1)
    x = x0 + (x1 - x0) * smooth(u)
    z = FOOT_RADIUS + SWING_HEIGHT * math.sin(math.pi * u)
    return np.array([x, y, z])


def foot_positions(phi):
    """The four feet in the base frame (rows FL, FR, RL, RR)."""
    return np.array([world_to_base(foot_world(leg, phi), phi) for leg in range(4)])
