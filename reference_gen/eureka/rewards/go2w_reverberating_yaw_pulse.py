"""Hand-written reward for Go2-W Reverberating Yaw Pulse: a yaw twist that rings down like a
damped oscillation.

Reward yaw rate weighted by a decaying envelope exp(-t / TAU) (strong twisting early, little
late), penalise twisting late in the episode, stay on the spot and upright on all four wheels;
pay a little for torque and jerky actions.
"""

import numpy as np

TAU = 0.9  # s, decay time constant of the envelope
MAX_YAW_RATE = 4.0  # rad/s, rewarded at most
W_PULSE = 1.0
W_RING_DOWN = 0.02
W_STAY = 0.3
W_UPRIGHT = 0.3
W_TORQUE = 1e-5
W_ACTION_RATE = 0.01


def compute_reward(s):
    envelope = np.exp(-s.time / TAU)
    yaw_rate = s.base_ang_vel[:, 2]
    pulse = W_PULSE * envelope * np.minimum(np.abs(yaw_rate), MAX_YAW_RATE) / MAX_YAW_RATE
    ring_down = -W_RING_DOWN * (1.0 - envelope) * yaw_rate**2
    drift = np.sum(s.base_lin_vel[:, :2] ** 2, axis=1)
    stay = W_STAY * np.exp(-drift / 0.05)
    upright = W_UPRIGHT * np.exp(-np.sum(s.projected_gravity[:, :2] ** 2, axis=1) / 0.05)
    torque = -W_TORQUE * np.sum(s.joint_torque**2, axis=1)
    action_rate = -W_ACTION_RATE * np.sum((s.action - s.prev_action) ** 2, axis=1)
    components = {
        "yaw_pulse": pulse,
        "ring_down": ring_down,
        "stay_in_place": stay,
        "upright": upright,
        "torque": torque,
        "action_rate": action_rate,
    }
    return sum(components.values()), components
