"""Hand-written reward for Go2-W Trot: a diagonal trot at 0.5 m/s on locked wheels.

As the Go2 trot, at the Go2-W's height, plus a penalty on wheel spin: the wheels are meant
to act as locked, round feet.
"""

import numpy as np

TARGET_SPEED = 0.5  # m/s forward
BASE_HEIGHT = 0.395  # m
W_SPEED = 1.0
W_STEADY = 0.3
W_UPRIGHT = 0.3
W_HEIGHT = 0.2
W_GAIT = 0.3
W_WHEEL_LOCK = 0.002
W_TORQUE = 1e-5
W_ACTION_RATE = 0.01


def compute_reward(s):
    vel = s.base_lin_vel_b
    speed = W_SPEED * np.exp(-np.square(vel[:, 0] - TARGET_SPEED) / 0.1)
    wobble = vel[:, 1] ** 2 + vel[:, 2] ** 2 + np.sum(s.base_ang_vel_b**2, axis=1)
    steady = W_STEADY * np.exp(-wobble / 0.5)
    upright = W_UPRIGHT * np.exp(-np.sum(s.projected_gravity[:, :2] ** 2, axis=1) / 0.05)
    height = W_HEIGHT * np.exp(-np.square(s.base_pos[:, 2] - BASE_HEIGHT) / 0.002)
    c = s.contacts
    diagonal = (c[:, 0] == c[:, 3]) & (c[:, 1] == c[:, 2]) & (c[:, 0] != c[:, 1])
    gait = W_GAIT * diagonal.astype(float)
    wheel_lock = -W_WHEEL_LOCK * np.sum(s.wheel_vel**2, axis=1)
    torque = -W_TORQUE * np.sum(s.joint_torque**2, axis=1)
    action_rate = -W_ACTION_RATE * np.sum((s.action - s.prev_action) ** 2, axis=1)
    components = {
        "speed": speed,
        "steady": steady,
        "upright": upright,
        "height": height,
        "diagonal_gait": gait,
        "wheel_lock": wheel_lock,
        "torque": torque,
        "action_rate": action_rate,
    }
    return sum(components.values()), components
