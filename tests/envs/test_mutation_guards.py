"""Behaviour a mutation review found untested: each test here failed with one plausible bug
put into the env, its rewards, observations, control, randomization, references or the
evaluation, and passes on the real code."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from mimic_envs.envs import rewards
from mimic_envs.envs.config import RandomizationConfig, RewardConfig
from mimic_envs.ground import rotations


def test_a_negated_base_quaternion_is_the_same_orientation(make_env):
    # q and -q are one rotation: the base orientation term must not care (double cover)
    a, b = make_env("go2_turn"), make_env("go2_turn")
    a.reset(seed=0)
    b.reset(seed=0)
    b.unwrapped.data.qpos[3:7] *= -1.0
    mujoco.mj_forward(b.unwrapped.model, b.unwrapped.data)
    *_, ia = a.step(np.zeros(12))
    *_, ib = b.step(np.zeros(12))
    assert ib["tracking_errors"]["E_RR"] == pytest.approx(ia["tracking_errors"]["E_RR"], abs=1e-6)
    assert ib["reward_terms"]["reward_root_rot"] == pytest.approx(
        ia["reward_terms"]["reward_root_rot"], abs=1e-6
    )


def test_the_root_pos_weight_key_sets_its_own_term(make_env):
    env = make_env("go2_trot", reward__root_pos_weight=0.0)
    env.reset(seed=0)
    *_, info = env.playback_step()
    assert info["reward_terms"]["reward_root_pos"] == 0.0
    assert info["reward_terms"]["reward_root_rot"] == pytest.approx(0.075)


def test_soft_limit_costs_use_the_configured_fractions(make_env):
    import dataclasses

    from mimic_envs.envs import rewards

    env = make_env("go2_trot")
    env.reset(seed=0)
    u, spec = env.unwrapped, env.unwrapped.robot_spec
    s = u.core.state(slice(None), np.zeros((1, 12)))
    q = 0.5 * (spec.joint_lower + spec.joint_upper) + 0.97 * 0.5 * (
        spec.joint_upper - spec.joint_lower
    )
    v = np.concatenate(
        [0.95 * np.asarray(spec.velocity_limit), np.zeros(s.joint_vel.shape[1] - 12)]
    )
    s = dataclasses.replace(s, joint_pos=q[None], joint_vel=v[None])
    _, terms, _ = rewards.evaluate(
        s, rewards.RewardParams.from_config(u.config.reward), u.core.reward_context
    )
    half = 0.5 * (spec.joint_upper - spec.joint_lower)
    assert float(terms["cost_joint_pos_limit"][0]) == pytest.approx(
        -1.0 * np.sum((0.97 - 0.95) * half)
    )
    assert float(terms["cost_joint_vel_limit"][0]) == pytest.approx(
        -0.1 * np.sum(0.05 * np.asarray(spec.velocity_limit))
    )


def _upside_down(env):
    u = env.unwrapped
    u.data.qpos[2] = 0.05  # on its back, the trunk (half height 0.057) in the floor
    u.data.qpos[3:7] = rotations.quat_from_euler([math.pi, 0.0, 0.0])
    mujoco.mj_forward(u.model, u.data)


@pytest.mark.parametrize("grace", [0, 3])
def test_grace_steps_delays_the_first_ending_check(make_env, grace):
    env = make_env("go2_trot", termination__max_root_rot_error=None, termination__grace_steps=grace)
    env.reset(seed=0)
    _upside_down(env)
    n = 0
    while True:
        n += 1
        *_, terminated, _, info = env.step(np.zeros(12))
        if terminated:
            break
    assert info["termination_reason"] == "fell" and n == grace + 1


def test_fell_wins_over_pose_deviation(make_env):
    env = make_env("go2_trot")
    env.reset(seed=0)
    env.step(np.zeros(12))
    _upside_down(env)  # on its back: fell, and 3.14 rad off: pose_deviation
    *_, terminated, _, info = env.step(np.zeros(12))
    assert terminated and info["tracking_errors"]["E_RR"] > 1.0
    assert info["termination_reason"] == "fell"


def test_goal_velocity_and_phase_channels_on_a_turning_reference(make_env):
    env = make_env("go2_turn", obs_mode="dict")
    env.reset(seed=0, options={"phase": 0.3})
    obs, *_ = env.step(np.zeros(12))
    u = env.unwrapped
    t, lt = obs["teacher"], u.obs_layout["teacher"]
    target = u.reference_target(offset=1)
    v_ref = rotations.quat_rotate_inverse(target["base_quat"], target["base_lin_vel"])
    w_ref = rotations.quat_rotate_inverse(target["base_quat"], target["base_ang_vel"])
    np.testing.assert_allclose(t[lt["goal/ref_lin_vel"]], v_ref, atol=1e-5)
    np.testing.assert_allclose(t[lt["goal/ref_ang_vel"]], w_ref, atol=1e-5)
    ph = t[lt["goal/phase"]]
    assert ph[2] == pytest.approx(math.cos(2 * math.pi * ph[0]), abs=1e-6)


def test_wheel_feedforward_alone_keeps_the_default_leg_pose(make_env):
    env = make_env("go2w_trot", control__wheel_feedforward=True)
    env.reset(seed=0)
    u, spec = env.unwrapped, env.unwrapped.robot_spec
    env.step(np.zeros(16))
    np.testing.assert_allclose(u.data.ctrl[:12], spec.default_pose)


def test_wheels_spin_backwards(make_env):
    env = make_env("go2w_trot")
    env.reset(seed=0)
    u, spec = env.unwrapped, env.unwrapped.robot_spec
    env.step(np.concatenate([np.zeros(12), np.full(4, -0.5)]))
    np.testing.assert_allclose(u.data.ctrl[12:], -0.5 * spec.wheel_velocity_limit)


def test_friction_dr_param_is_normalized_by_the_half_width(make_env):
    env = make_env("go2_trot", randomize=True)
    _, info = env.reset(seed=4)
    u = env.unwrapped
    lo, hi = RandomizationConfig().friction_range
    f = u.model.geom_friction[u.model.geom(u.robot_spec.contact_geoms[0]).id, 0]
    from mimic_envs.robots import load as load_robot

    f0 = (
        load_robot("go2")
        .compile_model()
        .geom_friction[u.model.geom(u.robot_spec.contact_geoms[0]).id, 0]
    )
    assert info["dr_params"][0] == pytest.approx((f - f0) / (0.5 * (hi - lo)))


def test_contacts_take_the_nearest_keyframe(references):
    ref = references["go2_trot"]
    assert ref.contacts.any() and not ref.contacts.all()  # a trot: feet lift
    n = ref.num_frames - 1
    phases = np.arange(n + 1) / n
    np.testing.assert_array_equal(ref.sample(phases).contacts, ref.contacts)
    np.testing.assert_array_equal(ref.sample(phases[:-1] + 0.4 / n).contacts, ref.contacts[:-1])
    np.testing.assert_array_equal(ref.sample(phases[:-1] + 0.6 / n).contacts, ref.contacts[1:])


def test_eval_angular_velocity_error_agrees_on_a_turning_robot(make_env):
    from mimic_envs.evaluation import TRACKING_KEYS, squared_tracking_errors

    env = make_env("go2_turn")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(10):
        *_, term, trunc, info = env.step(rng.uniform(-0.3, 0.3, 12))
        e = squared_tracking_errors(env)
        assert math.sqrt(e[TRACKING_KEYS.index("E_AV")]) == pytest.approx(
            info["tracking_errors"]["E_AV"], abs=1e-9
        )
        if term or trunc:
            break


WEIGHT_KEYS = [(t.name, t.config_keys[0]) for t in rewards.TERMS]


@pytest.mark.parametrize(("term", "key"), WEIGHT_KEYS, ids=[k for _, k in WEIGHT_KEYS])
def test_each_weight_key_scales_its_own_term_and_no_other(make_env, term, key):
    """A term reading another term's weight field (equal defaults hide it) is caught."""
    default = getattr(RewardConfig(), key.split("__", 1)[1])
    a, b = make_env("go2_turn"), make_env("go2_turn", **{key: 2.0 * default})
    rng = np.random.default_rng(1)
    for env in (a, b):
        env.reset(seed=0)
    for _ in range(3):
        action = rng.uniform(-0.5, 0.5, 12)
        *_, ia = a.step(action)
        *_, ib = b.step(action)
    for name, value in ia["reward_terms"].items():
        expected = 2.0 * value if name == term else value
        assert ib["reward_terms"][name] == pytest.approx(expected, rel=1e-9, abs=1e-12), name
