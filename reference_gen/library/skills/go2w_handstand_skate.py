"""Go2-W Handstand Skate: a handstand on the front wheels, which drive it forward at 0.4 m/s.

Skill: "the wheeled quadruped balances nose-down on its front legs with the rear legs raised, and
skates forward on its driven front wheels". The pose is the one of the handstand walk, but the
front legs do not step: both front wheels stay on the ground and roll.

Rolling without slipping: a rolling wheel's axle moves with the robot, so the front feet are
FIXED in the base frame (the whole robot translates), and the wheels spin at the speed that
matches the ground speed, omega = v / r (the sway turns the calves by a few hundredths of a
radian per second, negligible next to the 4.65 rad/s of rolling).

Sign (checked in MuJoCo with the Go2-W model): the wheel joints turn about the wheel's +y axis
(the robot's left), and a POSITIVE wheel velocity rolls the robot FORWARD (+x): with all four
wheels servoed to +5 rad/s the robot drove 0.5 m in +x in 2 s. (A wheel spinning at +w about
+y moves its bottom point backward at w r, so it pushes the robot forward.)

A gentle fore-aft balancing sway (the torso pitches by +-PITCH_SWAY while the wheels keep the
contacts under the centre of mass) makes the balance visible; the wheel axles stay on the
ground throughout. CYCLIC: one sway period per cycle.
"""

import math

import numpy as np

DURATION = 2.0  # s
CYCLIC = True
AERIAL = False

SPEED = 0.4  # m/s forward
WHEEL_RADIUS = 0.086  # m
WHEEL_SPEED = SPEED / WHEEL_RADIUS  # rad/s, positive rolls forward (4.65)

PITCH = 1.15  # rad nose-down (66 deg), as in the handstand walk
PITCH_SWAY = 0.03  # rad, balancing sway around PITCH
BASE_HEIGHT = 0.56  # m
# Front wheel axles relative to the base origin in the WORLD frame: a little behind the base
# origin so that the centre of mass stands over them.
FRONT_X = -0.02
FRONT_Y = 0.142
# Rear legs folded up over the body, fixed in the base frame.
REAR_FEET = np.array([[-0.40, 0.142, -0.06], [-0.40, -0.142, -0.06]])


def base_position(phi):
    """Constant forward speed at a constant height (the legs absorb the sway)."""
    x = SPEED * DURATION * phi
    return (x, 0.0, BASE_HEIGHT)


def base_orientation(phi):
    """Nose-down handstand pitch with a slow balancing sway."""
    return (0.0, PITCH + PITCH_SWAY * math.sin(2.0 * math.pi * phi), 0.0)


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
    """Front wheel axles on the ground, rolling along with the base; rear legs folded."""
    bx, by, _ = base_position(phi)
    front = [world_to_base((bx + FRONT_X, by + y, WHEEL_RADIUS), phi) for y in (FRONT_Y, -FRONT_Y)]
    return np.array([front[0], front[1], REAR_FEET[0], REAR_FEET[1]])


def wheel_velocities(phi):
    """Front wheels drive at the ground speed; the raised rear wheels are still."""
    return np.array([WHEEL_SPEED, WHEEL_SPEED, 0.0, 0.0])
