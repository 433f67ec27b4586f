"""Hand-written reward for Go2 Bound: front pair, then rear pair, then a flight, at 1 m/s.

Track the forward speed, reward the two leg pairs moving together (front feet in the same
contact state, rear feet likewise, the pairs not both down), a brief flight with no foot down,
no roll or heading drift (pitching is part of a bound), and pay a little for torque and
jerky actions.
"""

import numpy as np

TARGET_SPEED = 1.0  # m/s forward
W_SPEED = 1.0
W_PAIRS = 0.4
W_FLIGHT = 0.3
W_STEADY = 0.3
W_TORQUE = 1e-5
W_ACTION_RATE = 0.01


def compute_reward(s):
    speed = W_SPEED * np.exp(-np.square(s.base_lin_vel_b[:, 0] - TARGET_SPEED) / 0.2)
    c = s.contacts
    paired = (c[:, 0] == c[:, 1]) & (c[:, 2] == c[:, 3]) & ~np.all(c, axis=1)
    pairs = W_PAIRS * paired.astype(float)
    flight = W_FLIGHT * (~np.any(c, axis=1)).astype(float)
    drift = s.projected_gravity[:, 1] ** 2 + s.base_ang_vel_b[:, 0] ** 2 * 0.1
    drift = drift + s.base_ang_vel_b[:, 2] ** 2 * 0.1 + s.base_lin_vel_b[:, 1] ** 2
    steady = W_STEADY * np.exp(-drift / 0.1)
    torque = -W_TORQUE * np.sum(s.joint_torque**2, axis=1)
    action_rate = -W_ACTION_RATE * np.sum((s.action - s.prev_action) ** 2, axis=1)
    components = {
        "speed": speed,
        "paired_legs": pairs,
        "flight": flight,
        "steady": steady,
        "torque": torque,
        "action_rate": action_rate,
    }
    return sum(components.values()), components
