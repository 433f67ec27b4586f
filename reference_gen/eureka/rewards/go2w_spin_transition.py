"""Hand-written reward for Go2-W Spin Transition: one full turn in place on the wheels, via a
compact spinning stance and back.

Reward yaw rate in the middle of the skill clock (0.2 <= phase <= 0.8), the wheels drawn in
under the body (|x| of the end effectors near 0.12 m) while spinning and back out (0.19 m)
before and after, staying on the spot, upright, all wheels down; pay a little for torque and
jerky actions.
"""

import numpy as np

MAX_YAW_RATE = 5.0  # rad/s, rewarded at most
X_STAND, X_SPIN = 0.19, 0.12  # m, |x| of the wheels in the two stances
W_SPIN = 1.0
W_STANCE = 0.3
W_STAY = 0.3
W_UPRIGHT = 0.2
W_WHEELS_DOWN = 0.2
W_TORQUE = 1e-5
W_ACTION_RATE = 0.01


def compute_reward(s):
    spinning = (s.phase >= 0.2) & (s.phase <= 0.8)
    yaw_rate = np.abs(s.base_ang_vel[:, 2])
    spin = W_SPIN * spinning * np.minimum(yaw_rate, MAX_YAW_RATE) / MAX_YAW_RATE
    target_x = np.where(spinning, X_SPIN, X_STAND)
    stance_error = np.mean((np.abs(s.ee_pos_b[:, :, 0]) - target_x[:, None]) ** 2, axis=1)
    stance = W_STANCE * np.exp(-stance_error / 0.001)
    stay = W_STAY * np.exp(-np.sum(s.base_lin_vel[:, :2] ** 2, axis=1) / 0.05)
    upright = W_UPRIGHT * np.exp(-np.sum(s.projected_gravity[:, :2] ** 2, axis=1) / 0.05)
    down = W_WHEELS_DOWN * np.all(s.contacts, axis=1).astype(float)
    torque = -W_TORQUE * np.sum(s.joint_torque**2, axis=1)
    action_rate = -W_ACTION_RATE * np.sum((s.action - s.prev_action) ** 2, axis=1)
    components = {
        "yaw_spin": spin,
        "stance": stance,
        "stay_in_place": stay,
        "upright": upright,
        "wheels_down": down,
        "torque": torque,
        "action_rate": action_rate,
    }
    return sum(components.values()), components
