"""Reward kernels and costs: the independent scalar formulas the env is checked against."""

from __future__ import annotations

import math

import numpy as np
import pytest
import reward_oracle as rewards  # the independent scalar formulas (tests/envs/reward_oracle.py)

from mimic_envs.envs.config import RewardConfig
from mimic_envs.ground import rotations

PARAMS = rewards.RewardParams.from_config(RewardConfig())


def _state(rng: np.random.Generator) -> dict[str, np.ndarray]:
    return {
        "joint_pos": rng.normal(size=12),
        "joint_vel": rng.normal(size=16),
        "root_pos": rng.normal(size=3),
        "root_quat": rotations.quat_normalize(rng.normal(size=4)),
        "root_lin_vel": rng.normal(size=3),
        "root_ang_vel": rng.normal(size=3),
        "ee_pos": rng.normal(size=(4, 3)),
    }


def _errors(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> np.ndarray:
    return rewards.imitation_errors(**a, **{f"ref_{k}": v for k, v in b.items()})


def test_kernel_is_one_at_zero_error_and_falls_with_error():
    assert rewards.exp_kernel(0.0, 5.0) == 1.0
    values = rewards.exp_kernel(np.array([0.0, 0.1, 0.5, 2.0]), 5.0)
    assert np.all(np.diff(values) < 0) and values[-1] > 0


def test_perfect_match_earns_the_sum_of_weights():
    s = _state(np.random.default_rng(0))
    e = _errors(s, s)
    np.testing.assert_allclose(e, 0.0, atol=1e-12)
    terms = rewards.imitation_terms(e, PARAMS)
    np.testing.assert_allclose(terms, PARAMS.imitation_weights)
    assert terms.sum() == pytest.approx(PARAMS.max_imitation_reward) == pytest.approx(1.0)


@pytest.mark.parametrize("term", range(len(rewards.IMITATION_TERMS)))
def test_each_term_falls_as_its_error_grows(term):
    rng = np.random.default_rng(1)
    s = _state(rng)
    keys = [
        "joint_pos",
        "joint_vel",
        "root_pos",
        "root_quat",
        "root_lin_vel",
        "root_ang_vel",
        "ee_pos",
    ]
    key = keys[term]
    previous = math.inf
    for scale in (0.0, 0.05, 0.2, 0.5):
        t = dict(s)
        if key == "root_quat":
            t[key] = rotations.quat_mul(s[key], rotations.quat_from_euler([scale, 0.0, 0.0]))
        else:
            t[key] = s[key] + scale
        value = rewards.imitation_terms(_errors(t, s), PARAMS)[term]
        assert value < previous or scale == 0.0
        previous = value


def test_root_rotation_error_is_the_angle():
    q = rotations.quat_from_euler([0.0, 0.0, 0.3])
    assert rewards.rotation_error(q, np.array([1.0, 0, 0, 0])) == pytest.approx(0.3)
    assert rewards.rotation_error(q, -q) == pytest.approx(0.0, abs=1e-7)  # double cover


def test_end_effector_error_is_relative_to_the_base():
    s = _state(np.random.default_rng(2))
    moved = dict(s, root_pos=s["root_pos"] + 1.0, ee_pos=s["ee_pos"] + 1.0)
    e = _errors(moved, s)
    assert e[6] == pytest.approx(0.0, abs=1e-12) and e[2] == pytest.approx(3.0)


def test_regularizers():
    a, b = np.ones(12), np.zeros(12)
    assert rewards.action_rate_cost(a, b) == 12.0
    assert rewards.joint_vel_cost(2 * a) == 48.0
    assert rewards.joint_acc_cost(a, b, 0.02) == pytest.approx(12 / 0.02**2)
    lower, upper = -np.ones(12), np.ones(12)
    assert rewards.joint_pos_limit_cost(0.9 * a, lower, upper, 0.95) == 0.0
    assert rewards.joint_pos_limit_cost(a, lower, upper, 0.9) == pytest.approx(12 * 0.1)
    assert rewards.joint_pos_limit_cost(-a, lower, upper, 0.9) == pytest.approx(12 * 0.1)
    assert rewards.limit_cost(np.full(12, -10.0), np.full(12, 10.0), 0.9) == pytest.approx(12.0)
    assert rewards.limit_cost(np.full(12, 5.0), np.full(12, 10.0), 0.9) == 0.0
    assert all(w <= 0 for w in PARAMS.regularizer_weights)


def test_tracking_errors_in_physical_units():
    s = _state(np.random.default_rng(3))
    t = dict(s)
    t["root_pos"] = s["root_pos"] + np.array([0.3, 0.4, 0.0])
    t["joint_pos"] = s["joint_pos"] + 0.1
    t["root_quat"] = rotations.quat_mul(s["root_quat"], rotations.quat_from_euler([0.0, 0.2, 0.0]))
    args = {k: v for k, v in t.items() if k != "ee_pos"}
    refs = {f"ref_{k}": v for k, v in s.items() if k != "ee_pos"}
    err = rewards.tracking_errors(**args, **refs)
    assert set(err) == set(rewards.TRACKING_ERRORS)
    assert err["E_RP"] == pytest.approx(0.5)
    assert err["E_JR"] == pytest.approx(0.1)
    assert err["E_RR"] == pytest.approx(0.2)
    assert err["E_JV"] == err["E_LV"] == err["E_AV"] == 0.0
