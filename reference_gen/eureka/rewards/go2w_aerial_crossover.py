"""Hand-written reward for Go2-W Aerial Crossover: carving forward on the wheels while
alternating diagonal pairs lift off and cross the body's midline in the air.

Reward forward speed along the heading, wheels rolling at ground speed, one diagonal pair
lifted while the other rolls, and lifted feet swung across the midline (a left foot to the
right of the body axis, a right foot to the left); keep the torso upright; pay a little for
torque and jerky actions.
"""

import numpy as np

TARGET_SPEED = 1.0  # m/s forward
WHEEL_RADIUS = 0.086  # m
W_SPEED = 1.0
W_ROLLING = 0.3
W_DIAGONAL_LIFT = 0.5
W_CROSSOVER = 0.5
W_UPRIGHT = 0.3
W_TORQUE = 1e-5
W_ACTION_RATE = 0.01

LEFT = np.array([1.0, -1.0, 1.0, -1.0])  # +1 for the left legs FL, RL


def heading_speed(s):
    w, x, y, z = s.base_quat[:, 0], s.base_quat[:, 1], s.base_quat[:, 2], s.base_quat[:, 3]
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return s.base_lin_vel[:, 0] * np.cos(yaw) + s.base_lin_vel[:, 1] * np.sin(yaw)


def compute_reward(s):
    v = heading_speed(s)
    speed = W_SPEED * np.exp(-np.square(v - TARGET_SPEED) / 0.2)
    c = s.contacts
    rolling_error = np.where(c, s.wheel_vel - v[:, None] / WHEEL_RADIUS, 0.0)
    rolling = W_ROLLING * np.exp(-np.sum(rolling_error**2, axis=1) / 20.0)
    pair_a = ~c[:, 0] & ~c[:, 3] & c[:, 1] & c[:, 2]
    pair_b = ~c[:, 1] & ~c[:, 2] & c[:, 0] & c[:, 3]
    lift = W_DIAGONAL_LIFT * (pair_a | pair_b).astype(float)
    across = np.clip(-LEFT * s.ee_pos_b[:, :, 1], 0.0, 0.05) / 0.05  # past the midline
    crossover = W_CROSSOVER * np.sum(np.where(c, 0.0, across), axis=1) / 2.0
    upright = W_UPRIGHT * np.exp(-np.sum(s.projected_gravity[:, :2] ** 2, axis=1) / 0.1)
    torque = -W_TORQUE * np.sum(s.joint_torque**2, axis=1)
    action_rate = -W_ACTION_RATE * np.sum((s.action - s.prev_action) ** 2, axis=1)
    components = {
        "speed": speed,
        "wheel_rolling": rolling,
        "diagonal_lift": lift,
        "crossover": crossover,
        "upright": upright,
        "torque": torque,
        "action_rate": action_rate,
    }
    return sum(components.values()), components
