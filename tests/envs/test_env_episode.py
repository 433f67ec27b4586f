"""Episode mechanics: seeding, RSI, termination reasons, bad actions, divergence, cycles."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from mimic_envs.ground import rotations


def _rollout(env, seed: int, steps: int, action_seed: int = 0) -> list:
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(action_seed)
    out = [np.asarray(obs).copy()]
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(
            rng.uniform(-1, 1, env.action_space.shape)
        )
        out.append(
            (np.asarray(obs).copy(), reward, terminated, truncated, info["termination_reason"])
        )
        if terminated or truncated:
            obs, _ = env.reset()
            out.append(np.asarray(obs).copy())
    return out


def _same(a: list, b: list) -> bool:
    for x, y in zip(a, b, strict=True):
        if isinstance(x, tuple):
            if not (np.array_equal(x[0], y[0]) and x[1:] == y[1:]):
                return False
        elif not np.array_equal(x, y):
            return False
    return True


@pytest.mark.parametrize("randomize", [False, True])
@pytest.mark.parametrize("name", ["go2_trot", "go2w_trot"])
def test_seeds_reproduce_episodes_exactly(make_env, name, randomize):
    kwargs = {"randomize": randomize, "randomization__push_interval_s": (0.1, 0.3)}
    a = _rollout(make_env(name, **kwargs), seed=7, steps=80)
    b = _rollout(make_env(name, **kwargs), seed=7, steps=80)
    c = _rollout(make_env(name, **kwargs), seed=8, steps=80)
    assert _same(a, b)
    assert not _same(a, c)


def test_reset_twice_with_the_same_seed_restores_the_model(make_env):
    env = make_env("go2_trot", randomize=True)
    obs1, info1 = env.reset(seed=3)
    friction = env.unwrapped.model.geom_friction.copy()
    env.reset(seed=4)
    obs2, info2 = env.reset(seed=3)
    np.testing.assert_array_equal(obs1, obs2)
    np.testing.assert_array_equal(info1["dr_params"], info2["dr_params"])
    np.testing.assert_array_equal(friction, env.unwrapped.model.geom_friction)


def test_reference_state_initialization(make_env, references):
    env = make_env("go2_trot", reference__init_phase="zero")
    _, info = env.reset(seed=0)
    assert info["phase"] == 0.0 and info["reference_index"] == 0
    u = env.unwrapped
    ref = references["go2_trot"]
    np.testing.assert_allclose(u.data.qpos[:3], ref.base_pos[0])
    np.testing.assert_allclose(u.data.qpos[u.robot_spec.leg_qpos_adr], ref.joint_pos[0])
    np.testing.assert_allclose(u.data.qvel[:3], ref.base_lin_vel[0], atol=1e-9)
    np.testing.assert_allclose(u.data.qvel[u.robot_spec.leg_dof_adr], ref.joint_vel[0], atol=1e-9)
    random_env = make_env("go2_trot")
    phases = {random_env.reset(seed=s)[1]["phase"] for s in range(20)}
    assert len(phases) > 5 and all(0.0 <= p < 1.0 for p in phases)
    _, info = random_env.reset(seed=0, options={"phase": 0.4})
    assert info["phase"] == pytest.approx(0.4)
    with pytest.raises(ValueError, match="unknown reset options"):
        random_env.reset(options={"phaze": 0.5})


def test_rsi_sets_world_linear_and_body_angular_velocity(make_env):
    env = make_env("go2_turn")
    env.reset(seed=0)
    u = env.unwrapped
    target = u.reference_target()
    rot = u.data.xmat[1].reshape(3, 3)
    np.testing.assert_allclose(u.data.qvel[:3], target["base_lin_vel"], atol=1e-12)
    np.testing.assert_allclose(rot @ u.data.qvel[3:6], target["base_ang_vel"], atol=1e-12)
    assert abs(target["base_ang_vel"][2]) > 0.5  # the turning trot really turns


def test_upside_down_robot_fell(make_env):
    env = make_env("go2_trot", termination__max_root_rot_error=None)
    env.reset(seed=0)
    u = env.unwrapped
    u.data.qpos[2] = 0.06  # on its back: the trunk (half height 0.057) touches the floor
    u.data.qpos[3:7] = rotations.quat_from_euler([math.pi, 0.0, 0.0])
    mujoco.mj_forward(u.model, u.data)
    reasons = []
    for _ in range(5):
        *_, terminated, truncated, info = env.step(np.zeros(12))
        reasons.append(info["termination_reason"])
        if terminated:
            break
    assert reasons[-1] == "fell" and terminated and not truncated
    assert reasons[0] is None  # not checked on the first step after reset


@pytest.mark.parametrize("name", ["go2_trot", "go2w_trot"])
def test_zero_gains_collapse_and_fall(make_env, name):
    env = make_env(name, termination__max_root_pos_error=None, termination__max_root_rot_error=None)
    env.reset(seed=0, options={"phase": 0.0})
    m = env.unwrapped.model
    m.actuator_gainprm[:12, 0] = 0.0
    m.actuator_biasprm[:12, 1:3] = 0.0
    for _ in range(150):
        *_, terminated, _, info = env.step(np.zeros(env.action_space.shape))
        if terminated:
            break
    assert info["termination_reason"] == "fell"
    env.reset(seed=0)  # randomization off: a reset keeps the user's edits
    assert m.actuator_gainprm[0, 0] == 0.0


def test_pose_deviation(make_env):
    env = make_env("go2_trot")
    env.reset(seed=0)
    env.step(np.zeros(12))
    u = env.unwrapped
    u.data.qpos[0] += 1.0
    mujoco.mj_forward(u.model, u.data)
    *_, terminated, _, info = env.step(np.zeros(12))
    assert terminated and info["termination_reason"] == "pose_deviation"
    assert info["tracking_errors"]["E_RP"] > 0.5


def test_non_cyclic_reference_ends_the_episode(make_env):
    env = make_env("go2_crouch")
    env.reset(seed=0, options={"phase": 0.0})
    n = round(1.0 / env.unwrapped.dt)
    steps = 0
    truncated = False
    while not truncated and steps < n + 5:
        *_, terminated, truncated, info = env.playback_step()
        steps += 1
    assert steps == n and truncated and not terminated
    assert info["termination_reason"] == "reference_end" and info["phase"] == 1.0


def test_timeout(make_env):
    env = make_env("go2_trot", termination__episode_length_s=0.2)
    env.reset(seed=0)
    steps = 0
    truncated = False
    while not truncated and steps < 20:
        *_, terminated, truncated, info = env.playback_step()
        steps += 1
    assert steps == 10 and info["termination_reason"] == "timeout" and not terminated


def test_nan_and_out_of_range_actions(make_env):
    env, clean = make_env("go2w_trot"), make_env("go2w_trot")
    env.reset(seed=2)
    clean.reset(seed=2)
    bad = np.full(16, 0.3)
    bad[[1, 5, 13]] = np.nan
    bad[2], bad[14] = 7.0, -np.inf
    good = np.where(np.isnan(bad), 0.0, np.clip(bad, -1, 1))
    obs, reward, _, _, info = env.step(bad)
    obs_c, reward_c, _, _, info_c = clean.step(good)
    assert info["action_nan"] and not info_c["action_nan"]
    np.testing.assert_array_equal(obs, obs_c)
    assert reward == reward_c and np.isfinite(obs).all()
    d = env.unwrapped.data
    assert np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all() and np.isfinite(d.ctrl).all()
    assert (
        env.unwrapped.obs_layout["proprio/last_action"].stop
        - env.unwrapped.obs_layout["proprio/last_action"].start
        == 16
    )
    np.testing.assert_allclose(
        obs[env.unwrapped.obs_layout["proprio/last_action"]], good.astype(np.float32)
    )
    with pytest.raises(ValueError, match=r"action must have shape \(16,\)"):
        env.step(np.zeros(12))


def test_action_mapping_and_feedforward(make_env):
    env = make_env("go2w_trot")
    env.reset(seed=0)
    u, spec = env.unwrapped, env.unwrapped.robot_spec
    a = np.concatenate([np.full(12, 0.1), np.full(4, 0.5)])
    env.step(a)
    expected = np.clip(
        spec.default_pose + 0.1 * u.leg_action_scale, spec.joint_lower, spec.joint_upper
    )
    np.testing.assert_allclose(u.data.ctrl[:12], expected)
    np.testing.assert_allclose(u.data.ctrl[12:], 0.5 * spec.wheel_velocity_limit)
    env.step(np.ones(16))
    np.testing.assert_allclose(
        u.data.ctrl[:12], np.minimum(spec.default_pose + u.leg_action_scale, spec.joint_upper)
    )
    # the default scale reaches the whole joint range from the default pose
    assert np.all(spec.default_pose + u.leg_action_scale >= spec.joint_upper - 1e-12) or np.all(
        spec.default_pose - u.leg_action_scale <= spec.joint_lower + 1e-12
    )
    ff = make_env("go2w_trot", control__reference_feedforward=True, control__wheel_feedforward=True)
    ff.reset(seed=0)
    ff.step(np.zeros(16))
    target = ff.unwrapped.reference_target()
    np.testing.assert_allclose(ff.unwrapped.data.ctrl[:12], target["joint_pos"])
    np.testing.assert_allclose(ff.unwrapped.data.ctrl[12:], target["joint_vel"][12:])


@pytest.mark.parametrize("how", ["huge_qvel", "nan_qvel", "huge_qacc"])
def test_divergence_ends_the_episode_and_reset_is_clean(make_env, how):
    env = make_env("go2_trot")
    env.reset(seed=0)
    env.step(np.zeros(12))
    d, m = env.unwrapped.data, env.unwrapped.model
    if how == "huge_qvel":
        d.qvel[:] = 1e6
    elif how == "nan_qvel":
        d.qvel[6] = np.nan
    else:
        m.opt.gravity[2] = -1e12  # qfrc_applied is not part of the batched state
    obs, reward, terminated, truncated, info = env.step(np.zeros(12))
    assert info["diverged"] and info["termination_reason"] == "diverged"
    assert terminated and not truncated and reward == 0.0
    assert np.isfinite(obs).all() and env.observation_space.contains(obs)
    assert sum(info["reward_terms"].values()) == 0.0
    m.opt.gravity[2] = -9.81
    obs, _ = env.reset(seed=1)
    assert np.isfinite(obs).all() and not any(d.warning[i].number for i in range(len(d.warning)))
    *_, terminated, _, info = env.step(np.zeros(12))
    assert not info["diverged"] and not terminated
    del m


def _check_layout(layout: dict[str, slice], size: int) -> None:
    covered = np.zeros(size, dtype=int)
    for sl in layout.values():
        covered[sl] += 1
    assert (covered == 1).all(), "channels must tile the observation exactly"
    starts = [sl.start for sl in layout.values()]
    assert starts == sorted(starts)


@pytest.mark.parametrize("robot", ["go2", "go2w"])
@pytest.mark.parametrize("mode", ["teacher", "student", "dict"])
def test_obs_layout_covers_the_observation(make_env, robot, mode):
    env = make_env(f"{robot}_trot", obs_mode=mode)
    obs, _ = env.reset(seed=0)
    layout = env.unwrapped.obs_layout
    if mode == "dict":
        assert set(layout) == {"teacher", "student", "privileged"}
        for key, sub in layout.items():
            _check_layout(sub, obs[key].shape[0])
        teacher = layout["teacher"]
        priv = layout["privileged"]
        for name, sl in priv.items():
            np.testing.assert_array_equal(obs["privileged"][sl], obs["teacher"][teacher[name]])
    else:
        _check_layout(layout, obs.shape[0])


def test_channels_hold_what_their_names_say(make_env):
    env = make_env("go2w_trot", obs_mode="dict")
    env.reset(seed=0)
    obs, *_ = env.step(np.zeros(16))
    u, spec = env.unwrapped, env.unwrapped.robot_spec
    t, lt = obs["teacher"], u.obs_layout["teacher"]
    s, ls = obs["student"], u.obs_layout["student"]
    d = u.data
    f32 = np.float32
    np.testing.assert_allclose(t[lt["proprio/root_quat"]], d.qpos[3:7].astype(f32))
    np.testing.assert_allclose(t[lt["proprio/joint_pos"]], d.qpos[spec.leg_qpos_adr].astype(f32))
    jdof = np.concatenate([spec.leg_dof_adr, spec.wheel_dof_adr]).astype(int)
    np.testing.assert_allclose(t[lt["proprio/joint_vel"]], d.qvel[jdof].astype(f32))
    np.testing.assert_allclose(t[lt["privileged/base_height"]], [d.qpos[2]], rtol=1e-6)
    rot = d.xmat[1].reshape(3, 3)
    np.testing.assert_allclose(s[ls["proprio/projected_gravity"]], rot.T @ [0, 0, -1], atol=1e-6)
    np.testing.assert_allclose(
        t[lt["privileged/base_lin_vel"]], rot.T @ d.qvel[:3], rtol=1e-5, atol=1e-6
    )
    target = u.reference_target(offset=1)
    np.testing.assert_allclose(
        t[lt["goal/ref_root_quat"]], target["base_quat"], rtol=1e-6, atol=1e-7
    )
    np.testing.assert_allclose(
        t[lt["goal/root_pos_error"]],
        rot.T @ (target["base_pos"] - d.qpos[:3]),
        rtol=1e-5,
        atol=1e-6,
    )
    ee = np.array([d.site(n).xpos for n in spec.end_effector_sites])
    np.testing.assert_allclose(
        t[lt["goal/ee_error"]].reshape(4, 3), (target["ee_pos"] - ee) @ rot, rtol=1e-5, atol=1e-6
    )
    phase = t[lt["goal/phase"]]
    assert phase[0] == pytest.approx(target["phase"])
    assert phase[1] == pytest.approx(math.sin(2 * math.pi * phase[0]), abs=1e-6)
    look = t[lt["privileged/lookahead_joint_pos"]].reshape(3, 12)
    for row, offset in zip(look, (1, 5, 10), strict=True):
        np.testing.assert_allclose(
            row, u.reference_target(offset)["joint_pos"], rtol=1e-6, atol=1e-7
        )
    contacts = t[lt["privileged/contacts"]]
    assert set(np.unique(contacts)) <= {0.0, 1.0} and contacts.sum() >= 2
    assert lt["goal/ee_error"] and "goal/ref_root_quat" not in ls and "history" in ls


def test_student_history(make_env):
    env = make_env("go2_trot", obs_mode="student", observation__history_length=4)
    obs0, _ = env.reset(seed=0)
    lay = env.unwrapped.obs_layout
    proprio = [n for n in lay if n.startswith("proprio/")]

    def frame(obs: np.ndarray) -> np.ndarray:
        return np.concatenate([obs[lay[n]] for n in proprio])

    size = len(frame(obs0))
    hist = obs0[lay["history"]].reshape(4, size)
    np.testing.assert_array_equal(hist, np.tile(frame(obs0), (4, 1)))  # filled at reset
    frames = [frame(obs0)]
    for _ in range(6):
        obs, *_ = env.step(np.zeros(12))
        hist = obs[lay["history"]].reshape(4, size)
        np.testing.assert_array_equal(hist, np.array(([frames[0]] * 4 + frames)[-4:]))
        frames.append(frame(obs))


def test_cyclic_root_offset_is_carried(make_env, references):
    env = make_env("go2_trot")
    env.reset(seed=0, options={"phase": 0.0})
    u = env.unwrapped
    xs, cycles = [], []
    for _ in range(3 * 25 + 5):
        *_, info = env.playback_step()
        xs.append(u.reference_target()["base_pos"][0])
        cycles.append(info["cycle"])
    xs = np.array(xs)
    assert max(cycles) == 3
    assert np.all(np.diff(xs) > 0), "the target keeps moving forward across cycle boundaries"
    assert xs[-1] == pytest.approx(0.3 * len(xs) * u.dt, rel=1e-6)
    assert u.data.qpos[0] == pytest.approx(xs[-1])  # playback carries the robot along


def test_turning_trot_carries_yaw_and_stays_continuous(make_env, references):
    env = make_env("go2_turn")
    env.reset(seed=0, options={"phase": 0.0})
    u = env.unwrapped
    pos, yaw = [], []
    for _ in range(60):
        env.playback_step()
        t = u.reference_target()
        pos.append(t["base_pos"])
        yaw.append(rotations.quat_yaw(t["base_quat"]))
    steps = np.linalg.norm(np.diff(pos, axis=0), axis=1)
    np.testing.assert_allclose(steps, 0.3 * u.dt, rtol=1e-3)  # no jump at cycle boundaries
    np.testing.assert_allclose(np.unwrap(yaw), 0.8 * u.dt * np.arange(1, 61), atol=1e-9)


def test_docstring_table_matches_the_layouts(make_env):
    """The Observation Space table of the class docstring states the real index ranges."""
    from mimic_envs.envs import MimicEnv

    envs = {r: make_env(f"{r}_trot", obs_mode="dict").unwrapped for r in ("go2", "go2w")}
    rows = [ln.strip() for ln in MimicEnv.__doc__.splitlines() if ln.strip().startswith("| ")]
    checked = 0
    for row in rows:
        cells = [c.strip() for c in row.strip("|").split("|")]
        name = cells[0]
        if (
            name not in envs["go2"].obs_layout["teacher"]
            and name not in envs["go2"].obs_layout["student"]
        ):
            continue
        for col, key in ((1, "teacher"), (2, "student")):
            if not cells[col]:
                assert name not in envs["go2"].obs_layout[key]
                continue
            ranges = [r.strip() for r in cells[col].split("/")]
            for robot, text in zip(("go2", "go2w"), ranges * (3 - len(ranges)), strict=True):
                sl = envs[robot].obs_layout[key][name]
                lo, _, hi = text.partition("-")
                assert (int(lo), int(hi or lo)) == (sl.start, sl.stop - 1), (name, key, robot)
            checked += 1
    assert checked >= 30
