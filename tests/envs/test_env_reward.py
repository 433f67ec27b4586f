"""Reward in the env: exact tracking earns the maximum, terms sum to the reward, agree with
the pure functions, and random actions earn clearly less."""

from __future__ import annotations

import numpy as np
import pytest
import reward_oracle as rewards  # the independent scalar formulas (tests/envs/reward_oracle.py)

IMITATION_KEYS = [f"reward_{n}" for n in rewards.IMITATION_TERMS]


def _imitation(info: dict) -> float:
    return sum(info["reward_terms"][k] for k in IMITATION_KEYS)


@pytest.mark.parametrize("name", ["go2_trot", "go2w_trot", "go2_crouch", "go2_turn"])
def test_following_the_reference_earns_the_maximum(make_env, name):
    env = make_env(name)
    env.reset(seed=0, options={"phase": 0.0})
    top = env.max_imitation_reward
    assert top == pytest.approx(1.0)
    steps = 0
    for _ in range(60):  # more than one cycle of the 0.5 s trot
        _, reward, terminated, truncated, info = env.playback_step()
        steps += 1
        assert _imitation(info) >= 0.99 * top
        assert reward <= _imitation(info) + 1e-12  # regularizers only subtract
        assert max(info["tracking_errors"].values()) < 1e-6
        assert not terminated, info["termination_reason"]
        if truncated:
            assert info["termination_reason"] == "reference_end"
            break
    assert steps >= 25


@pytest.mark.parametrize("robot", ["go2", "go2w"])
def test_random_actions_earn_clearly_less(make_env, robot):
    env = make_env(f"{robot}_trot")
    env.action_space.seed(0)

    def mean_imitation(policy) -> float:
        env.reset(seed=1)
        values = []
        for _ in range(100):
            if policy == "reference":
                *_, terminated, truncated, info = env.playback_step()
            else:
                *_, terminated, truncated, info = env.step(env.action_space.sample())
            values.append(_imitation(info))
            if terminated or truncated:
                break
        return float(np.mean(values)), len(values)

    best, n_best = mean_imitation("reference")
    rand, n_rand = mean_imitation("random")
    assert best >= 0.99
    assert rand < 0.8 * best, (rand, best)
    assert n_rand < n_best  # the random policy falls or drifts away and is terminated early


def test_reward_terms_sum_to_the_reward_exactly(make_env):
    env = make_env("go2w_trot", randomize=True)
    env.reset(seed=3)
    env.action_space.seed(3)
    for _ in range(40):
        _, reward, terminated, truncated, info = env.step(env.action_space.sample())
        terms = info["reward_terms"]
        assert list(terms) == list(rewards.TERM_NAMES)
        assert sum(terms.values()) == reward
        assert all(v >= 0 for k, v in terms.items() if k.startswith("reward_"))
        assert all(v <= 0 for k, v in terms.items() if k.startswith("cost_"))
        assert set(info["tracking_errors"]) == set(rewards.TRACKING_ERRORS)
        if terminated or truncated:
            env.reset()


@pytest.mark.parametrize("name", ["go2_trot", "go2w_trot", "go2_turn"])
def test_env_terms_agree_with_the_pure_functions(make_env, name):
    env = make_env(name, reward__joint_vel_cost_weight=-1e-3)
    u = env.unwrapped
    spec = u.robot_spec
    env.reset(seed=5)
    env.action_space.seed(5)
    prev_action = np.zeros(env.action_space.shape)
    prev_vel = u.data.qvel[spec.leg_dof_adr].copy()
    for _ in range(30):
        action = env.action_space.sample() * 0.3
        _, _, terminated, truncated, info = env.step(action)
        d, ref = u.data, u.reference_target()
        jdof = np.concatenate([spec.leg_dof_adr, spec.wheel_dof_adr]).astype(int)
        quat = d.qpos[3:7].copy()
        state = {
            "joint_pos": d.qpos[spec.leg_qpos_adr],
            "joint_vel": d.qvel[jdof],
            "root_pos": d.qpos[:3],
            "root_quat": quat,
            "root_lin_vel": d.qvel[:3],
            "root_ang_vel": d.xmat[1].reshape(3, 3) @ d.qvel[3:6],
        }
        target = {
            "ref_joint_pos": ref["joint_pos"],
            "ref_joint_vel": ref["joint_vel"],
            "ref_root_pos": ref["base_pos"],
            "ref_root_quat": ref["base_quat"],
            "ref_root_lin_vel": ref["base_lin_vel"],
            "ref_root_ang_vel": ref["base_ang_vel"],
        }
        sites = [d.site(s).xpos for s in spec.end_effector_sites]
        e = rewards.imitation_errors(
            **state, **target, ee_pos=np.array(sites), ref_ee_pos=ref["ee_pos"]
        )
        expected = rewards.imitation_terms(e, rewards.RewardParams.from_config(u.config.reward))
        got = [info["reward_terms"][k] for k in IMITATION_KEYS]
        np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-12)
        errs = rewards.tracking_errors(**state, **target)
        for k, v in errs.items():
            assert info["tracking_errors"][k] == pytest.approx(v, rel=1e-9, abs=1e-12)
        clipped = np.clip(action, -1, 1)
        assert info["reward_terms"]["cost_action_rate"] == pytest.approx(
            -0.01 * rewards.action_rate_cost(clipped, prev_action)
        )
        vel = d.qvel[spec.leg_dof_adr]
        assert info["reward_terms"]["cost_joint_vel"] == pytest.approx(
            -1e-3 * rewards.joint_vel_cost(vel)
        )
        assert info["reward_terms"]["cost_joint_acc"] == pytest.approx(
            -2.5e-7 * rewards.joint_acc_cost(vel, prev_vel, u.dt)
        )
        lim = rewards.joint_pos_limit_cost(
            d.qpos[spec.leg_qpos_adr], spec.joint_lower, spec.joint_upper, 0.95
        )
        assert info["reward_terms"]["cost_joint_pos_limit"] == pytest.approx(-lim, abs=1e-12)
        torque = rewards.limit_cost(d.actuator_force[:12], spec.torque_limit, 0.9)
        assert info["reward_terms"]["cost_torque_limit"] == pytest.approx(-0.01 * torque, abs=1e-12)
        prev_action, prev_vel = clipped, vel.copy()
        if terminated or truncated:
            break


def test_weights_and_scales_are_overridable(make_env):
    env = make_env("go2_trot", reward__joint_pos_weight=2.0, reward={"end_effector_weight": 0.0})
    assert env.max_imitation_reward == pytest.approx(2.5 - 0.15)
    env.reset(seed=0)
    *_, info = env.playback_step()
    assert info["reward_terms"]["reward_joint_pos"] == pytest.approx(2.0)
    assert info["reward_terms"]["reward_end_effector"] == 0.0
