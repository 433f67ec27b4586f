"""Hand-written reward for Go2-W Side Flip: a full 360 degree roll through the air.

Reward a roll rate about the body's longitudinal axis (either way), height and being
airborne while the skill clock is in its flight part, and an upright, still stance at the end
(phase >= 0.8); keep pitch and yaw out of it; pay a little for torque and jerky actions.
"""

import numpy as np

STAND_HEIGHT = 0.40  # m
MAX_ROLL_RATE = 10.0  # rad/s, the spin rewarded at most
W_SPIN = 1.0
W_HEIGHT = 1.0
W_AIRBORNE = 0.3
W_LANDING = 1.0
W_NO_TWIST = 0.2
W_TORQUE = 1e-5
W_ACTION_RATE = 0.01


def compute_reward(s):
    roll_rate = np.abs(s.base_ang_vel_b[:, 0])
    spin = W_SPIN * np.clip(roll_rate, 0.0, MAX_ROLL_RATE) / MAX_ROLL_RATE
    flight_part = (s.phase > 0.25) & (s.phase < 0.75)
    height = W_HEIGHT * flight_part * np.clip(s.base_pos[:, 2] - STAND_HEIGHT, 0.0, 0.4)
    airborne = W_AIRBORNE * (flight_part & ~np.any(s.contacts, axis=1)).astype(float)
    upright = np.exp(-np.sum(s.projected_gravity[:, :2] ** 2, axis=1) / 0.05)
    upright = upright * (s.projected_gravity[:, 2] < 0.0)
    still = np.exp(-np.sum(s.base_ang_vel**2, axis=1) / 2.0)
    landing = W_LANDING * (s.phase >= 0.8) * upright * still
    twist = s.base_ang_vel_b[:, 1] ** 2 + s.base_ang_vel_b[:, 2] ** 2
    no_twist = W_NO_TWIST * np.exp(-twist / 1.0)
    torque = -W_TORQUE * np.sum(s.joint_torque**2, axis=1)
    action_rate = -W_ACTION_RATE * np.sum((s.action - s.prev_action) ** 2, axis=1)
    components = {
        "roll_spin": spin,
        "flight_height": height,
        "airborne": airborne,
        "upright_landing": landing,
        "no_twist": no_twist,
        "torque": torque,
        "action_rate": action_rate,
    }
    return sum(components.values()), components
