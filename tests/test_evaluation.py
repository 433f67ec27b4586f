"""`mimic eval`'s tracking errors: the paper's mean squared errors, checked on hand-computed
states, and the per-step figures kept under their explicit names."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import mimic_envs  # noqa: F401  (registers the env ids)
from mimic_envs.evaluation import (
    PER_STEP_KEYS,
    TRACKING_KEYS,
    EpisodeTrace,
    RandomPolicy,
    ZeroPolicy,
    condition_env_kwargs,
    evaluate_policy,
    squared_tracking_errors,
    tracking_figures,
)
from mimic_envs.ground import rotations


@pytest.fixture
def trot_env():
    env = gym.make("mimic_envs:MimicGo2-Trot-v0", reference__init_phase="zero")
    env.reset(seed=0)
    yield env
    env.close()


def _displace(env, dp, yaw, joint, joint_vel, dv, dw_body) -> None:
    """Put the robot on its reference row, then move it away by the given amounts."""
    u = env.unwrapped
    u.set_state_from_reference()
    spec, d = u.robot_spec, u.data
    d.qpos[:3] += dp
    d.qpos[3:7] = rotations.quat_mul(rotations.quat_from_yaw(yaw), d.qpos[3:7].copy())
    d.qpos[spec.leg_qpos_adr[0]] += joint
    d.qvel[spec.leg_dof_adr[3]] += joint_vel
    d.qvel[:3] += dv
    d.qvel[3:6] += dw_body


def test_squared_errors_of_a_hand_made_state(trot_env):
    # Root 0.1 m ahead and 0.2 m up, turned 0.3 rad about the vertical, one joint 0.6 rad off,
    # one joint 1.2 rad/s off, root velocity (0.3, 0.4, 0) m/s and yaw rate 0.5 rad/s off.
    _displace(trot_env, [0.1, 0.0, 0.2], 0.3, 0.6, 1.2, [0.3, 0.4, 0.0], [0.0, 0.0, 0.5])
    e = squared_tracking_errors(trot_env)
    assert e == pytest.approx(
        [0.01 + 0.04, 0.09, 0.36 / 12, 1.44 / 12, 0.09 + 0.16, 0.25], abs=1e-9
    )
    _displace(trot_env, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert squared_tracking_errors(trot_env) == pytest.approx(np.zeros(6), abs=1e-12)


def test_figures_are_means_over_all_steps_and_keep_the_per_step_names():
    a = EpisodeTrace(
        squared=[
            np.array([0.04, 0.01, 0.0, 1.0, 0.25, 0.0]),
            np.array([0.0, 0.09, 0.2, 3.0, 0, 1]),
        ],
        errors=[{"E_RP": 0.2, "E_RR": 0.1}, {"E_RP": 0.0, "E_RR": 0.3}],
    )
    b = EpisodeTrace(squared=[np.array([0.02, 0.02, 0.1, 2.0, 0.5, 2.0])], errors=[{"E_RP": 0.4}])
    fig = tracking_figures([a, b])
    # E_RP = (0.04 + 0 + 0.02) / 3: steps pooled over the episodes, not a mean of episode means
    assert fig["E_RP"] == pytest.approx(0.02)
    assert fig["E_RR"] == pytest.approx(0.04)
    assert fig["E_JR"] == pytest.approx(0.1)
    assert fig["E_JV"] == pytest.approx(2.0)
    assert fig["E_LV"] == pytest.approx(0.25)
    assert fig["E_AV"] == pytest.approx(1.0)
    assert fig["E_RP_norm"] == pytest.approx(0.2)  # (0.2 + 0 + 0.4) / 3
    assert fig["E_RR_angle"] == pytest.approx(0.2)
    assert set(fig) == set(TRACKING_KEYS) | set(PER_STEP_KEYS.values())
    assert set(tracking_figures([a], "randomized_")) == {"randomized_" + k for k in fig}


def test_squared_errors_agree_with_the_env_per_step_errors():
    env = gym.make("mimic_envs:MimicGo2W-Trot-v0", reference__init_phase="zero")
    env.reset(seed=1)
    rng = np.random.default_rng(0)
    for _ in range(15):
        _, _, term, trunc, info = env.step(rng.uniform(-0.3, 0.3, env.action_space.shape))
        e, per_step = squared_tracking_errors(env), info["tracking_errors"]
        for i, key in enumerate(TRACKING_KEYS):
            if key in ("E_RP", "E_RR", "E_LV", "E_AV"):  # norms: their squares are the samples
                assert math.sqrt(e[i]) == pytest.approx(per_step[key], abs=1e-9)
        assert e[2] >= per_step["E_JR"] ** 2 - 1e-12  # mean of squares >= square of mean
        if term or trunc:
            break
    env.close()


def test_eval_reports_nominal_and_randomized_figures_labelled():
    figures = evaluate_policy(
        "MimicGo2-Trot-v0", ZeroPolicy(12), episodes=1, robustness_episodes=1, seed=0
    )
    for key in TRACKING_KEYS:
        assert figures[key] >= 0 and figures["randomized_" + key] >= 0
    for name in PER_STEP_KEYS.values():
        assert figures[name] >= 0 and figures["randomized_" + name] >= 0
    assert figures["E_RP"] >= figures["E_RP_norm"] ** 2 - 1e-12  # Jensen
    assert set(figures["conditions"]) == {"nominal", "randomized"}
    assert "success_rate" in figures


# ------------------------------------------------------------ the conditions' env arguments
class _Recorded(ZeroPolicy):
    """The zero policy, with env arguments recorded as a trained policy's are."""

    def __init__(self, env_kwargs: dict, action_dim: int = 12) -> None:
        super().__init__(action_dim)
        self.env_kwargs = env_kwargs


_TRAINED_RANDOMIZED = {
    "obs_mode": "teacher",
    "randomize": True,
    "randomization__enabled": True,
    "noise__enabled": True,
    "reference__init_phase": "zero",
    "randomization": {"push_velocity": 0.0},  # pushes off, in the group-dict form
}


def test_nominal_forces_randomization_noise_and_pushes_off():
    kwargs = condition_env_kwargs(_Recorded(_TRAINED_RANDOMIZED), None, "nominal")
    assert "randomize" not in kwargs and "randomization" not in kwargs
    assert kwargs["randomization__enabled"] is False and kwargs["noise__enabled"] is False
    assert kwargs["reference__init_phase"] == "zero" and kwargs["obs_mode"] == "teacher"
    env = gym.make("mimic_envs:MimicGo2-Trot-v0", **kwargs)
    cfg = env.unwrapped.config
    assert not cfg.randomization.enabled and not cfg.noise_enabled
    env.close()


def test_randomized_forces_randomization_noise_and_pushes_on():
    trained_nominal = {"randomize": False, "noise__enabled": False,
                       "randomization__push_interval_s": None}  # fmt: skip
    for recorded in (_TRAINED_RANDOMIZED, trained_nominal, {}):
        kwargs = condition_env_kwargs(_Recorded(recorded), None, "randomized")
        env = gym.make("mimic_envs:MimicGo2-Trot-v0", **kwargs)
        r = env.unwrapped.config.randomization
        assert r.enabled and env.unwrapped.config.noise_enabled, recorded
        assert r.push_interval_s is not None and r.push_velocity > 0, recorded
        env.close()


def test_explicit_env_kwargs_win_over_the_policys_own():
    policy = _Recorded({"control__reference_feedforward": True, "reward__root_pos_weight": 0.1})
    kwargs = condition_env_kwargs(policy, {"reward__root_pos_weight": 0.2})
    assert kwargs["control__reference_feedforward"] is True
    assert kwargs["reward__root_pos_weight"] == 0.2
    with pytest.raises(ValueError, match="condition must be one of nominal, randomized"):
        condition_env_kwargs(policy, None, "noisy")


def test_nominal_figures_of_a_policy_trained_randomized_do_not_depend_on_the_seed():
    """A run trained with randomization__enabled=true and reference__init_phase=zero: its
    nominal episodes are nominal (the same for every seed), and the phase key is no
    duplicate keyword of gym.make."""
    policy = _Recorded(_TRAINED_RANDOMIZED)
    a, b = (evaluate_policy("MimicGo2-Trot-v0", policy, episodes=1, robustness_episodes=0,
                            seed=seed) for seed in (0, 7))  # fmt: skip
    for key in TRACKING_KEYS:
        assert a[key] == b[key], key
    plain = evaluate_policy("MimicGo2-Trot-v0", ZeroPolicy(12), episodes=1, robustness_episodes=0)
    assert a["E_RP"] == plain["E_RP"]  # the randomized training changes nothing nominal


def test_the_policys_recorded_env_kwargs_are_used_by_default():
    ff = {"control__reference_feedforward": True}
    recorded = evaluate_policy("MimicGo2-Trot-v0", _Recorded(ff), episodes=1, robustness_episodes=0)
    explicit = evaluate_policy(
        "MimicGo2-Trot-v0", ZeroPolicy(12), episodes=1, robustness_episodes=0, env_kwargs=ff
    )
    plain = evaluate_policy("MimicGo2-Trot-v0", ZeroPolicy(12), episodes=1, robustness_episodes=0)
    assert recorded["E_RP"] == explicit["E_RP"] != plain["E_RP"]


def test_deterministic_nominal_episodes_are_counted_once():
    det = evaluate_policy("MimicGo2-Trot-v0", ZeroPolicy(12), episodes=4, robustness_episodes=0)
    assert det["nominal_deterministic"] is True
    assert det["episodes"] == 1 and det["episodes_requested"] == 4
    assert sum(det["termination_reasons"].values()) == 1
    one = evaluate_policy("MimicGo2-Trot-v0", ZeroPolicy(12), episodes=1, robustness_episodes=0)
    assert one["nominal_deterministic"] is None and one["E_RP"] == det["E_RP"]
    noisy = evaluate_policy(
        "MimicGo2-Trot-v0", RandomPolicy(12, seed=0), episodes=3, robustness_episodes=0
    )
    assert noisy["nominal_deterministic"] is False and noisy["episodes"] == 3
