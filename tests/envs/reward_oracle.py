"""Scalar, per-term reference formulas of the imitation reward, written independently of the env.

The tests check the env's batched terms (:mod:`mimic_envs.envs.rewards`) against these.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mimic_envs.envs.config import RewardConfig
from mimic_envs.ground import rotations

IMITATION_TERMS: tuple[str, ...] = (
    "joint_pos",
    "joint_vel",
    "root_pos",
    "root_rot",
    "root_lin_vel",
    "root_ang_vel",
    "end_effector",
)
REGULARIZER_TERMS: tuple[str, ...] = (
    "action_rate",
    "joint_vel",
    "joint_acc",
    "joint_pos_limit",
    "joint_vel_limit",
    "torque_limit",
)
TERM_NAMES: tuple[str, ...] = tuple(f"reward_{n}" for n in IMITATION_TERMS) + tuple(
    f"cost_{n}" for n in REGULARIZER_TERMS
)
"""Keys of ``info["reward_terms"]``: ``reward_*`` bonuses (>= 0), ``cost_*`` penalties (<= 0)."""
TRACKING_ERRORS: tuple[str, ...] = ("E_RP", "E_RR", "E_JR", "E_JV", "E_LV", "E_AV")
"""Keys of ``info["tracking_errors"]`` (the paper's metrics)."""


@dataclass(frozen=True)
class RewardParams:
    """Weights and scales as arrays (:data:`IMITATION_TERMS`, :data:`REGULARIZER_TERMS` order)."""

    imitation_weights: np.ndarray
    imitation_scales: np.ndarray
    regularizer_weights: np.ndarray

    @classmethod
    def from_config(cls, cfg: RewardConfig) -> RewardParams:
        """Collect ``<term>_weight`` / ``<term>_scale`` fields of a :class:`RewardConfig`."""
        w = np.array([getattr(cfg, f"{n}_weight") for n in IMITATION_TERMS])
        k = np.array([getattr(cfg, f"{n}_scale") for n in IMITATION_TERMS])
        reg_fields = {"joint_vel": "joint_vel_cost_weight"}
        reg = np.array([getattr(cfg, reg_fields.get(n, f"{n}_weight")) for n in REGULARIZER_TERMS])
        return cls(w, k, reg)

    @property
    def max_imitation_reward(self) -> float:
        """The imitation reward of a state that matches the reference exactly (sum of weights)."""
        return float(self.imitation_weights.sum())


# ------------------------------------------------------------------------ imitation kernels
def exp_kernel(error: np.ndarray | float, scale: np.ndarray | float) -> np.ndarray:
    """DeepMimic's tracking kernel ``exp(-scale * error)``: 1 at zero error, falling to 0."""
    return np.exp(-np.asarray(scale) * np.asarray(error))


def squared_error(x: np.ndarray, target: np.ndarray) -> float:
    """Sum of squared differences over all entries."""
    d = np.asarray(x, dtype=float) - np.asarray(target, dtype=float)
    return float(np.sum(d * d))


def rotation_error(quat: np.ndarray, target_quat: np.ndarray) -> float:
    """Angle (rad, in [0, pi]) of the rotation between two unit quaternions (w, x, y, z)."""
    return float(rotations.quat_angle(quat, target_quat))


def imitation_errors(
    *,
    joint_pos: np.ndarray,
    ref_joint_pos: np.ndarray,
    joint_vel: np.ndarray,
    ref_joint_vel: np.ndarray,
    root_pos: np.ndarray,
    ref_root_pos: np.ndarray,
    root_quat: np.ndarray,
    ref_root_quat: np.ndarray,
    root_lin_vel: np.ndarray,
    ref_root_lin_vel: np.ndarray,
    root_ang_vel: np.ndarray,
    ref_root_ang_vel: np.ndarray,
    ee_pos: np.ndarray,
    ref_ee_pos: np.ndarray,
) -> np.ndarray:
    """The seven squared errors e_m, in :data:`IMITATION_TERMS` order.

    All vectors are world frame; ``ee_pos`` / ``ref_ee_pos`` are (4, 3) end-effector
    positions (world), compared relative to their base position.
    """
    ee_rel = np.asarray(ee_pos) - np.asarray(root_pos)
    ref_ee_rel = np.asarray(ref_ee_pos) - np.asarray(ref_root_pos)
    return np.array(
        [
            squared_error(joint_pos, ref_joint_pos),
            squared_error(joint_vel, ref_joint_vel),
            squared_error(root_pos, ref_root_pos),
            rotation_error(root_quat, ref_root_quat) ** 2,
            squared_error(root_lin_vel, ref_root_lin_vel),
            squared_error(root_ang_vel, ref_root_ang_vel),
            squared_error(ee_rel, ref_ee_rel),
        ]
    )


def imitation_terms(errors: np.ndarray, params: RewardParams) -> np.ndarray:
    """Weighted kernels ``w_m exp(-k_m e_m)`` for the seven errors."""
    return params.imitation_weights * np.exp(-params.imitation_scales * errors)


# ----------------------------------------------------------------------------- regularizers
def action_rate_cost(action: np.ndarray, prev_action: np.ndarray) -> float:
    """``sum (a_t - a_{t-1})^2``."""
    return squared_error(action, prev_action)


def joint_vel_cost(joint_vel: np.ndarray) -> float:
    """``sum dq^2`` over the leg joints, (rad/s)^2."""
    v = np.asarray(joint_vel, dtype=float)
    return float(np.dot(v, v))


def joint_acc_cost(joint_vel: np.ndarray, prev_joint_vel: np.ndarray, dt: float) -> float:
    """``sum ((dq_t - dq_{t-1}) / dt)^2`` over the leg joints, (rad/s^2)^2."""
    return squared_error(joint_vel, prev_joint_vel) / (dt * dt)


def soft_range(
    lower: np.ndarray, upper: np.ndarray, fraction: float
) -> tuple[np.ndarray, np.ndarray]:
    """Shrink ``[lower, upper]`` about its centre to ``fraction`` of its width."""
    mid = 0.5 * (np.asarray(lower) + np.asarray(upper))
    half = 0.5 * (np.asarray(upper) - np.asarray(lower)) * fraction
    return mid - half, mid + half


def joint_pos_limit_cost(
    joint_pos: np.ndarray, lower: np.ndarray, upper: np.ndarray, fraction: float
) -> float:
    """Hinge: total angle (rad) by which joints leave the soft range (``fraction`` of the range)."""
    lo, hi = soft_range(lower, upper, fraction)
    q = np.asarray(joint_pos, dtype=float)
    return float(np.sum(np.maximum(q - hi, 0.0) + np.maximum(lo - q, 0.0)))


def limit_cost(value: np.ndarray, limit: np.ndarray, fraction: float) -> float:
    """Hinge: total amount by which ``|value|`` exceeds ``fraction * limit``."""
    v = np.abs(np.asarray(value, dtype=float))
    return float(np.sum(np.maximum(v - fraction * np.asarray(limit), 0.0)))


# ---------------------------------------------------------------------------- tracking errors
def tracking_errors(
    *,
    joint_pos: np.ndarray,
    ref_joint_pos: np.ndarray,
    joint_vel: np.ndarray,
    ref_joint_vel: np.ndarray,
    root_pos: np.ndarray,
    ref_root_pos: np.ndarray,
    root_quat: np.ndarray,
    ref_root_quat: np.ndarray,
    root_lin_vel: np.ndarray,
    ref_root_lin_vel: np.ndarray,
    root_ang_vel: np.ndarray,
    ref_root_ang_vel: np.ndarray,
) -> dict[str, float]:
    """The paper's tracking errors in physical units.

    Returns:
        ``E_RP`` root position error (m), ``E_RR`` root rotation error (rad), ``E_JR`` mean
        absolute joint position error (rad), ``E_JV`` mean absolute joint velocity error
        (rad/s, leg joints and wheels), ``E_LV`` root linear velocity error (m/s), ``E_AV`` root
        angular velocity error (rad/s).
    """
    jp = np.abs(np.asarray(joint_pos) - np.asarray(ref_joint_pos))
    jv = np.abs(np.asarray(joint_vel) - np.asarray(ref_joint_vel))
    return {
        "E_RP": math.sqrt(squared_error(root_pos, ref_root_pos)),
        "E_RR": rotation_error(root_quat, ref_root_quat),
        "E_JR": float(jp.mean()),
        "E_JV": float(jv.mean()),
        "E_LV": math.sqrt(squared_error(root_lin_vel, ref_root_lin_vel)),
        "E_AV": math.sqrt(squared_error(root_ang_vel, ref_root_ang_vel)),
    }
