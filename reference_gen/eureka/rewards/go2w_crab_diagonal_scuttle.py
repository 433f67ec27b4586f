"""Hand-written reward for Go2-W Crab Diagonal Scuttle: travelling at right angles to the
body axis, like a crab.

Reward sideways speed in the body frame (either way, 0.3 m/s), no forward or backward speed
and no turning (the travel stays perpendicular to the body), alternating diagonal steps,
locked wheels and an upright torso; pay a little for torque and jerky actions.
"""

import numpy as np

TARGET_SPEED = 0.3  # m/s sideways
W_SIDEWAYS = 1.0
W_NO_FORWARD = 0.3
W_NO_TURN = 0.2
W_GAIT = 0.2
W_UPRIGHT = 0.2
W_WHEEL_LOCK = 0.002
W_TORQUE = 1e-5
W_ACTION_RATE = 0.01


def compute_reward(s):
    vel = s.base_lin_vel_b
    sideways = W_SIDEWAYS * np.exp(-np.square(np.abs(vel[:, 1]) - TARGET_SPEED) / 0.02)
    no_forward = W_NO_FORWARD * np.exp(-(vel[:, 0] ** 2) / 0.02)
    no_turn = W_NO_TURN * np.exp(-(s.base_ang_vel[:, 2] ** 2) / 0.1)
    c = s.contacts
    stepping = (c[:, 0] == c[:, 3]) & (c[:, 1] == c[:, 2]) & (c[:, 0] != c[:, 1])
    gait = W_GAIT * stepping.astype(float)
    upright = W_UPRIGHT * np.exp(-np.sum(s.projected_gravity[:, :2] ** 2, axis=1) / 0.05)
    wheel_lock = -W_WHEEL_LOCK * np.sum(s.wheel_vel**2, axis=1)
    torque = -W_TORQUE * np.sum(s.joint_torque**2, axis=1)
    action_rate = -W_ACTION_RATE * np.sum((s.action - s.prev_action) ** 2, axis=1)
    components = {
        "sideways_speed": sideways,
        "no_forward": no_forward,
        "no_turn": no_turn,
        "diagonal_gait": gait,
        "upright": upright,
        "wheel_lock": wheel_lock,
        "torque": torque,
        "action_rate": action_rate,
    }
    return sum(components.values()), components
