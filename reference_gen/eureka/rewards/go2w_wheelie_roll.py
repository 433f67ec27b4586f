"""Hand-written reward for Go2-W Wheelie Roll: rolling forward at 0.5 m/s on the front
wheels, rear legs raised, torso parallel to the ground.

Reward a level torso, the rear end effectors high and off the ground, both front wheels down
and rolling at ground speed (0.5 / 0.086 = 5.81 rad/s), the base at wheelie height and
forward speed; pay a little for torque and jerky actions.
"""

import numpy as np

TARGET_SPEED = 0.5  # m/s forward
BASE_HEIGHT = 0.36  # m
WHEEL_RADIUS = 0.086  # m
W_LEVEL = 0.5
W_REAR_UP = 1.0
W_FRONT_ROLLING = 0.4
W_HEIGHT = 0.3
W_SPEED = 0.7
W_TORQUE = 1e-5
W_ACTION_RATE = 0.01


def compute_reward(s):
    level = W_LEVEL * np.exp(-np.sum(s.projected_gravity[:, :2] ** 2, axis=1) / 0.02)
    rear_height = s.ee_pos[:, 2:, 2] - WHEEL_RADIUS
    rear_up = np.mean(np.clip(rear_height, 0.0, 0.2) / 0.2, axis=1)
    rear_up = W_REAR_UP * rear_up * ~np.any(s.contacts[:, 2:], axis=1)
    wheel_error = np.sum((s.wheel_vel[:, :2] - TARGET_SPEED / WHEEL_RADIUS) ** 2, axis=1)
    front_down = np.all(s.contacts[:, :2], axis=1)
    rolling = W_FRONT_ROLLING * front_down * np.exp(-wheel_error / 4.0)
    height = W_HEIGHT * np.exp(-np.square(s.base_pos[:, 2] - BASE_HEIGHT) / 0.002)
    speed = W_SPEED * np.exp(-np.square(s.base_lin_vel_b[:, 0] - TARGET_SPEED) / 0.05)
    torque = -W_TORQUE * np.sum(s.joint_torque**2, axis=1)
    action_rate = -W_ACTION_RATE * np.sum((s.action - s.prev_action) ** 2, axis=1)
    components = {
        "level_torso": level,
        "rear_feet_up": rear_up,
        "front_wheels_rolling": rolling,
        "height": height,
        "speed": speed,
        "torque": torque,
        "action_rate": action_rate,
    }
    return sum(components.values()), components
