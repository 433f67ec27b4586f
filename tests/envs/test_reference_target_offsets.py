"""``reference_target(offset)`` / ``set_state_from_reference(offset)`` for any offset: a cyclic
reference continues into earlier and later cycles (what playback reaches), a non-cyclic one
holds its first frame before the start and its last after the end; and the warning for a
reference whose joints leave their range."""

from __future__ import annotations

import numpy as np
import pytest

KEYS = ("base_pos", "base_quat", "base_lin_vel", "joint_pos", "joint_vel", "ee_pos", "phase")


def _same(a: dict, b: dict) -> None:
    for k in KEYS:
        np.testing.assert_allclose(a[k], b[k], atol=1e-9, err_msg=k)


@pytest.mark.parametrize("name", ["go2_trot", "go2w_trot", "go2_turn"])
def test_cyclic_offsets_match_playback(make_env, name):
    env = make_env(name, reference__init_phase="zero")
    env.reset(seed=0)
    u = env.unwrapped
    n = u.core.track.num_steps
    ahead = {k: u.reference_target(k) for k in (0, 1, n - 1, n, 2 * n + 3, 1000)}
    start = u.reference_target(0)
    for k in range(1, 2 * n + 4):
        u.playback_step()
        if k in ahead:
            _same(u.reference_target(0), ahead[k])
    _same(u.reference_target(-(2 * n + 3)), start)  # back across cycles
    u.set_state_from_reference(-(2 * n + 3))
    np.testing.assert_allclose(u.data.qpos[:3], start["base_pos"], atol=1e-9)


def test_cyclic_offset_before_the_first_cycle(make_env):
    env = make_env("go2_turn", reference__init_phase="zero")  # each cycle turns and shifts
    env.reset(seed=0)
    u = env.unwrapped
    n = u.core.track.num_steps
    before = u.reference_target(-n - 3)  # in the cycle before cycle 0
    for _ in range(n):
        u.playback_step()
    _same(u.reference_target(-2 * n - 3), before)


@pytest.mark.parametrize("name", ["go2_crouch", "go2w_crouch"])
def test_non_cyclic_offsets_hold_the_ends(make_env, name):
    env = make_env(name, reference__init_phase="zero")
    env.reset(seed=0)
    u = env.unwrapped
    n = u.core.track.num_steps
    first, last = u.reference_target(0), u.reference_target(n)
    _same(u.reference_target(-5), first)
    _same(u.reference_target(10 * n), last)
    assert u.reference_target(-5)["phase"] == 0.0 and last["phase"] == 1.0


def test_a_reference_outside_the_joint_range_warns(references, tmp_path):
    import dataclasses
    import warnings

    from mimic_envs import references as registry
    from mimic_envs.envs import MimicEnv
    from mimic_envs.envs.reference_track import warn_joint_range
    from mimic_envs.references import write_npz_atomic
    from mimic_envs.robots import load as load_robot

    ref = references["go2_trot"]
    q = ref.joint_pos.copy()
    q[:, 0] = 10.0  # FL hip far outside its range
    bad = write_npz_atomic(dataclasses.replace(ref, joint_pos=q), tmp_path / "bad.npz")
    with pytest.warns(UserWarning, match=r"FL_hip_joint by 8\.95\d rad"):
        MimicEnv(reference=bad).close()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for robot, skill in [(r.robot, r.skill) for r in registry.list_references()]:
            warn_joint_range(registry.load(robot, skill), load_robot(robot))
