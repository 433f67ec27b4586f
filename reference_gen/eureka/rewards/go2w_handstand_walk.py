"""Hand-written reward for Go2-W Handstand Walk: nose-down on the front legs, rear legs
raised, walking forward at 0.4 m/s.

Reward the handstand pitch (projected gravity x = sin(pitch), about 0.91 at 66 degrees nose
down), no roll, the rear end effectors high above the ground and never touching it, at least
one front foot down, the base at handstand height and forward speed along the heading; pay a
little for torque and jerky actions.
"""

import numpy as np

TARGET_SPEED = 0.4  # m/s forward
TARGET_PITCH_SIN = 0.91  # sin(1.15 rad)
BASE_HEIGHT = 0.56  # m
WHEEL_RADIUS = 0.086  # m
W_PITCH = 1.0
W_REAR_UP = 1.0
W_FRONT_SUPPORT = 0.2
W_HEIGHT = 0.3
W_SPEED = 0.5
W_TORQUE = 1e-5
W_ACTION_RATE = 0.01


def heading_speed(s):
    w, x, y, z = s.base_quat[:, 0], s.base_quat[:, 1], s.base_quat[:, 2], s.base_quat[:, 3]
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return s.base_lin_vel[:, 0] * np.cos(yaw) + s.base_lin_vel[:, 1] * np.sin(yaw)


def compute_reward(s):
    g = s.projected_gravity
    pitch = W_PITCH * np.exp(-((g[:, 0] - TARGET_PITCH_SIN) ** 2 + g[:, 1] ** 2) / 0.05)
    rear_height = s.ee_pos[:, 2:, 2] - WHEEL_RADIUS
    rear_up = np.mean(np.clip(rear_height, 0.0, 0.3) / 0.3, axis=1)
    rear_up = W_REAR_UP * rear_up * ~np.any(s.contacts[:, 2:], axis=1)
    front = W_FRONT_SUPPORT * np.any(s.contacts[:, :2], axis=1).astype(float)
    height = W_HEIGHT * np.exp(-np.square(s.base_pos[:, 2] - BASE_HEIGHT) / 0.01)
    speed = W_SPEED * np.exp(-np.square(heading_speed(s) - TARGET_SPEED) / 0.05)
    torque = -W_TORQUE * np.sum(s.joint_torque**2, axis=1)
    action_rate = -W_ACTION_RATE * np.sum((s.action - s.prev_action) ** 2, axis=1)
    components = {
        "handstand_pitch": pitch,
        "rear_feet_up": rear_up,
        "front_support": front,
        "height": height,
        "speed": speed,
        "torque": torque,
        "action_rate": action_rate,
    }
    return sum(components.values()), components
