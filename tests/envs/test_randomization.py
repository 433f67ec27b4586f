"""Domain randomization and observation noise: ranges, restoring, seeding, one switch."""

from __future__ import annotations

import numpy as np
import pytest

from mimic_envs.envs import MimicEnvConfig
from mimic_envs.envs import randomization as dr
from mimic_envs.envs.config import RandomizationConfig
from mimic_envs.robots import load as load_robot


def test_off_by_default_and_nominal(make_env):
    env = make_env("go2_trot")
    _, info = env.reset(seed=0)
    u = env.unwrapped
    nominal = load_robot("go2").compile_model()
    np.testing.assert_array_equal(u.model.geom_friction, nominal.geom_friction)
    np.testing.assert_array_equal(u.model.body_mass, nominal.body_mass)
    np.testing.assert_array_equal(u.model.actuator_gainprm, nominal.actuator_gainprm)
    assert not info["dr_params"].any()
    assert not u.config.randomization.enabled and not u.config.noise_enabled


@pytest.mark.parametrize("how", ["randomize", "config", "override"])
def test_one_argument_enables_everything(make_env, how):
    kwargs = {
        "randomize": {"randomize": True},
        "config": {"config": {"randomization": {"enabled": True}}},
        "override": {"randomization__enabled": True},
    }[how]
    env = make_env("go2w_trot", **kwargs)
    _, info = env.reset(seed=0)
    u = env.unwrapped
    assert u.config.randomization.enabled and u.config.noise_enabled
    assert np.count_nonzero(info["dr_params"]) == len(dr.DR_PARAM_NAMES)


def test_samples_stay_in_range_and_never_compound(make_env):
    env = make_env("go2w_trot", randomize=True)
    u = env.unwrapped
    cfg = RandomizationConfig()
    nominal = load_robot("go2w").compile_model()
    base = 1
    ee = [u.model.geom(g).id for g in u.robot_spec.contact_geoms]
    for seed in range(25):
        _, info = env.reset(seed=seed)
        m = u.model
        f = m.geom_friction[ee, 0]
        assert np.all(f == f[0]) and cfg.friction_range[0] <= f[0] <= cfg.friction_range[1]
        assert m.geom_friction[0, 0] == f[0]  # the floor too
        offset = m.body_mass[base] - nominal.body_mass[base]
        assert (
            cfg.base_mass_offset_range[0] - 1e-9 <= offset <= cfg.base_mass_offset_range[1] + 1e-9
        )
        links = m.body_mass[2:] / nominal.body_mass[2:]
        assert np.all((links >= 0.9 - 1e-12) & (links <= 1.1 + 1e-12)) and np.ptp(links) > 0
        kp = m.actuator_gainprm[:12, 0] / nominal.actuator_gainprm[:12, 0]
        np.testing.assert_allclose(m.actuator_biasprm[:12, 1], -m.actuator_gainprm[:12, 0])
        kd = m.actuator_biasprm[:12, 2] / nominal.actuator_biasprm[:12, 2]
        assert 0.8 <= kp[0] <= 1.2 and np.ptp(kp) < 1e-12 and 0.8 <= kd[0] <= 1.2
        strength = m.actuator_forcerange[:, 1] / nominal.actuator_forcerange[:, 1]
        assert 0.9 <= strength[0] <= 1.1 and np.ptp(strength) < 1e-12
        np.testing.assert_allclose(m.actuator_gainprm[12:], nominal.actuator_gainprm[12:])  # wheels
        assert np.all(np.abs(info["dr_params"]) <= 2.0)
        np.testing.assert_allclose(info["dr_params"][4], (kp[0] - 1) / 0.2)


def test_dr_params_reach_the_privileged_observation(make_env):
    env = make_env("go2_trot", randomize=True, obs_mode="dict")
    obs, info = env.reset(seed=11)
    sl = env.unwrapped.obs_layout["privileged"]["privileged/dr_params"]
    np.testing.assert_allclose(obs["privileged"][sl], info["dr_params"].astype(np.float32))


def test_pushes_kick_the_base(make_env):
    only_push = {
        "randomization__enabled": True,
        "noise__enabled": False,
        **{
            f"randomization__{k}": None
            for k in (
                "friction_range",
                "base_mass_offset_range",
                "link_mass_scale_range",
                "motor_strength_range",
                "kp_scale_range",
                "kd_scale_range",
            )
        },
    }
    pushed = make_env(
        "go2_trot",
        **only_push,
        randomization__push_interval_s=(0.02, 0.02),
        randomization__push_velocity=1.0,
    )
    calm = make_env("go2_trot", **only_push, randomization__push_interval_s=None)
    pushed.reset(seed=4)
    calm.reset(seed=4)
    np.testing.assert_array_equal(pushed.unwrapped.data.qpos, calm.unwrapped.data.qpos)
    for _ in range(3):
        pushed.step(np.zeros(12))
        calm.step(np.zeros(12))
    diff = np.abs(pushed.unwrapped.data.qvel[:2] - calm.unwrapped.data.qvel[:2])
    assert diff.max() > 0.05


def test_observation_noise_touches_only_proprio(make_env):
    noisy = make_env("go2_trot", noise__enabled=True)
    clean = make_env("go2_trot")
    a, _ = noisy.reset(seed=2)
    b, _ = clean.reset(seed=2)
    layout = clean.unwrapped.obs_layout
    for name, sl in layout.items():
        if name.startswith("proprio/") and name != "proprio/last_action":
            assert not np.array_equal(a[sl], b[sl]), name
            assert np.abs(a[sl] - b[sl]).max() <= 1.5 + 1e-6
        else:
            np.testing.assert_array_equal(a[sl], b[sl], err_msg=name)


def test_perturbation_functions_draw_from_their_ranges():
    model = load_robot("go2").compile_model()
    nominal = dr.NominalModel.capture(model)
    rng = np.random.default_rng(0)
    values = [dr.randomize_friction(model, rng, (0.4, 1.25), np.array([0, 1])) for _ in range(200)]
    assert 0.4 <= min(values) < 0.5 and 1.15 < max(values) <= 1.25
    scales = [dr.randomize_kp(model, nominal, rng, (0.8, 1.2), np.arange(12)) for _ in range(50)]
    assert min(scales) >= 0.8 and max(scales) <= 1.2
    # never compounding: always relative to the nominal model
    np.testing.assert_allclose(
        model.actuator_gainprm[0, 0], nominal.actuator_gainprm[0, 0] * scales[-1]
    )
    nominal.restore(model)
    np.testing.assert_array_equal(model.geom_friction, nominal.geom_friction)
    assert dr.sample_push_delay(rng, (2.0, 2.0), 0.02) == 100
    assert np.all(np.abs(dr.sample_push(rng, 0.5)) <= 0.5)


def test_config_object_enables_randomization(ref_paths):
    from mimic_envs.envs import MimicEnv

    cfg = MimicEnvConfig(randomization=RandomizationConfig(enabled=True))
    env = MimicEnv(reference=ref_paths["go2_trot"], config=cfg)
    assert env.config.noise_enabled
    env.close()
