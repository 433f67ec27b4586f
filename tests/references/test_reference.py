"""`Reference`: validation, interpolation, derived velocities, file round trip."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mimic_envs.ground import rotations
from mimic_envs.references import InvalidReferenceError, Reference, load_file, write_npz_atomic
from mimic_envs.robots import load as load_robot
from mimic_envs.robots.kinematics import leg_fk


def make_reference(
    robot: str = "go2", frames: int = 21, cyclic: bool = True, skill: str = "Sway"
) -> Reference:
    """A small valid reference: the base sways forward and yaws while the legs bend."""
    spec = load_robot(robot)
    t = np.linspace(0.0, 1.0, frames)
    base_pos = np.stack(
        [0.2 * t, 0.02 * np.sin(2 * np.pi * t), spec.standing_height - 0.02 * np.sin(np.pi * t)], 1
    )
    rpy = np.stack([0.05 * np.sin(2 * np.pi * t), 0.1 * np.sin(2 * np.pi * t), 0.3 * t], 1)
    quat = rotations.quat_from_euler(rpy)
    joints = np.tile(spec.default_pose, (frames, 1))
    joints[:, 1::3] += 0.2 * np.sin(2 * np.pi * t)[:, None]
    feet_b = leg_fk(spec, joints)
    feet_w = rotations.quat_rotate(quat[:, None, :], feet_b) + base_pos[:, None, :]
    wheel = np.tile(np.linspace(0, 3, frames)[:, None], (1, spec.num_wheels))
    return Reference(
        base_pos=base_pos,
        base_quat=quat,
        joint_pos=joints,
        wheel_vel=wheel if spec.has_wheels else None,
        foot_pos=feet_w,
        contacts=np.ones((frames, 4), dtype=bool),
        meta={
            "robot": robot,
            "skill": skill,
            "duration_s": 2.0,
            "cyclic": cyclic,
            "aerial": False,
            "prompt": "sway",
            "generator": "test",
        },
    )


@pytest.mark.parametrize("robot", ["go2", "go2w"])
def test_round_trip_is_exact(tmp_path, robot):
    ref = make_reference(robot)
    path = write_npz_atomic(ref, tmp_path / "x.npz")
    back = load_file(path)
    for key in ("base_pos", "base_quat", "joint_pos", "wheel_vel", "foot_pos", "contacts"):
        np.testing.assert_array_equal(getattr(back, key), getattr(ref, key))
    assert back.meta == ref.meta
    assert back.contacts.dtype == bool
    np.testing.assert_array_equal(back.joint_vel, ref.joint_vel)


def test_attributes_and_meta():
    ref = make_reference("go2w")
    assert ref.robot == "go2w" and ref.skill == "Sway" and ref.meta["skill"] == "Sway"
    assert ref.num_frames == 21 and ref.dt == pytest.approx(0.1)
    assert ref.wheel_vel.shape == (21, 4)
    assert make_reference("go2").wheel_vel.shape == (21, 0)
    assert not ref.base_pos.flags.writeable


@pytest.mark.parametrize("cyclic", [True, False])
def test_sample_at_keyframe_phases_returns_keyframes(cyclic):
    ref = make_reference(cyclic=cyclic)
    phases = np.arange(ref.num_frames) / (ref.num_frames - 1)
    fr = ref.sample(phases)
    np.testing.assert_allclose(fr.base_pos, ref.base_pos, atol=1e-12)
    np.testing.assert_allclose(fr.base_quat, ref.base_quat, atol=1e-12)
    np.testing.assert_allclose(fr.joint_pos, ref.joint_pos, atol=1e-12)
    np.testing.assert_allclose(fr.foot_pos, ref.foot_pos, atol=1e-12)
    np.testing.assert_array_equal(fr.contacts, ref.contacts)
    one = ref.sample(phases[3])
    np.testing.assert_allclose(one.joint_pos, ref.joint_pos[3], atol=1e-12)


def test_sample_interpolates_linearly_and_slerps():
    ref = make_reference()
    mid = (2.5) / (ref.num_frames - 1)
    fr = ref.sample(mid)
    np.testing.assert_allclose(fr.base_pos, 0.5 * (ref.base_pos[2] + ref.base_pos[3]), atol=1e-12)
    q = fr.base_quat
    assert np.linalg.norm(q) == pytest.approx(1.0)
    half = rotations.quat_angle(ref.base_quat[2], q)
    assert half == pytest.approx(
        0.5 * rotations.quat_angle(ref.base_quat[2], ref.base_quat[3]), rel=1e-6
    )


def test_cyclic_wraps_and_noncyclic_clips():
    cyc = make_reference(cyclic=True)
    np.testing.assert_allclose(cyc.sample(1.25).joint_pos, cyc.sample(0.25).joint_pos)
    np.testing.assert_allclose(cyc.sample(-0.25).joint_pos, cyc.sample(0.75).joint_pos)
    once = make_reference(cyclic=False)
    np.testing.assert_allclose(once.sample(1.5).base_pos, once.base_pos[-1])
    np.testing.assert_allclose(once.sample(-1).base_pos, once.base_pos[0])


def test_derived_velocities_match_duration():
    # not cyclic: a cyclic reference that yaws also turns its path each cycle (cycle_transform)
    ref = make_reference(frames=201, cyclic=False)
    # base x moves 0.2 m over the 2 s duration: 0.1 m/s everywhere
    np.testing.assert_allclose(ref.base_lin_vel[:, 0], 0.1, atol=1e-9)
    # yaw goes 0 -> 0.3 rad over 2 s: world angular velocity z about 0.15 rad/s
    assert np.median(ref.base_ang_vel[:, 2]) == pytest.approx(0.15, rel=0.02)
    # thigh: 0.2 sin(2 pi t) over 2 s -> peak velocity 0.2 * 2 pi / 2
    assert np.abs(ref.joint_vel[:, 1]).max() == pytest.approx(0.2 * np.pi, rel=0.01)


def test_cycle_offset():
    ref = make_reference()
    shift, yaw = ref.cycle_offset
    np.testing.assert_allclose(shift, [0.2, 0.0, 0.0], atol=1e-12)
    assert yaw == pytest.approx(0.3)


def _with_orientation(ref: Reference, rpy: np.ndarray) -> Reference:
    return Reference(
        base_pos=ref.base_pos,
        base_quat=rotations.quat_from_euler(rpy),
        joint_pos=ref.joint_pos,
        foot_pos=ref.foot_pos,
        contacts=ref.contacts,
        meta=ref.meta,
    )


@pytest.mark.parametrize("pitch", [np.pi / 2, -np.pi / 2])
def test_cycle_offset_of_a_handstand_turning_at_pitch_90(pitch):
    """At pitch +-90 deg the base x axis is vertical and has no heading: the yaw change is the
    turn about world z that carries the first orientation onto the last."""
    ref = make_reference()
    t = np.linspace(0.0, 1.0, ref.num_frames)
    for roll in (0.0, 0.3):
        rpy = np.stack([np.full_like(t, roll), np.full_like(t, pitch), 0.5 * t], 1)
        rpy[:, 1] += 0.2 * np.sin(np.pi * t)  # leaves the handstand and comes back
        assert _with_orientation(ref, rpy).cycle_offset[1] == pytest.approx(0.5, abs=1e-12)
        wrapped = rpy * [1.0, 1.0, 7.0]  # 3.5 rad: the same as -2.78
        dyaw = _with_orientation(ref, wrapped).cycle_offset[1]
        assert dyaw == pytest.approx(3.5 - 2 * np.pi, abs=1e-12)


def test_cycle_offsets_of_the_built_in_references_are_their_heading_changes():
    """Away from pitch +-90 deg the yaw change is the base x axis's change of heading, bit for
    bit as before the handstand case was added."""
    from mimic_envs import references

    builtins = [e for e in references.list_references() if e.source == "builtin"]
    assert builtins
    for entry in builtins:
        ref = references.load_file(entry.path)
        heading = float(
            rotations.quat_yaw(ref.base_quat[-1]) - rotations.quat_yaw(ref.base_quat[0])
        )
        shift, dyaw = ref.cycle_offset
        assert dyaw == (heading + np.pi) % (2 * np.pi) - np.pi, entry.skill
        assert np.array_equal(shift, ref.base_pos[-1] - ref.base_pos[0])


def _corrupt(tmp_path, **changes):
    ref = make_reference()
    arrays = ref.to_npz_dict()
    arrays.update(changes)
    path = tmp_path / "bad.npz"
    np.savez(path, **arrays)
    return path


def test_nan_is_rejected_naming_file_and_field(tmp_path):
    ref = make_reference()
    jp = np.array(ref.joint_pos)
    jp[5, 3] = np.nan
    path = _corrupt(tmp_path, joint_pos=jp)
    with pytest.raises(
        InvalidReferenceError, match=r"bad\.npz: field 'joint_pos' has a non-finite value.*frame 5"
    ):
        load_file(path)


def test_non_unit_quaternion_is_rejected(tmp_path):
    q = np.array(make_reference().base_quat)
    q[7] *= 1.1
    path = _corrupt(tmp_path, base_quat=q)
    with pytest.raises(
        InvalidReferenceError,
        match=r"bad\.npz: field 'base_quat' is not a unit quaternion at frame 7",
    ):
        load_file(path)


def test_wrong_dof_is_rejected(tmp_path):
    jp = np.zeros((21, 19))
    path = _corrupt(tmp_path, joint_pos=jp)
    with pytest.raises(
        InvalidReferenceError,
        match=r"field 'joint_pos' has shape \(21, 19\), expected \(21, 12\); robot 'go2' has 12 leg joints",
    ):
        load_file(path)


def test_go2w_without_wheel_velocities_is_rejected():
    ref = make_reference("go2")
    with pytest.raises(
        InvalidReferenceError, match=r"'wheel_vel' has shape \(21, 0\), expected \(21, 4\)"
    ):
        Reference(
            base_pos=ref.base_pos,
            base_quat=ref.base_quat,
            joint_pos=ref.joint_pos,
            foot_pos=ref.foot_pos,
            contacts=ref.contacts,
            wheel_vel=np.zeros((21, 0)),
            meta={**ref.meta, "robot": "go2w"},
        )


def test_missing_meta_key_and_bad_meta(tmp_path):
    meta = json.loads(str(make_reference().to_npz_dict()["meta"]))
    del meta["duration_s"]
    with pytest.raises(InvalidReferenceError, match=r"field 'meta.duration_s' is missing"):
        load_file(_corrupt(tmp_path, meta=np.array(json.dumps(meta))))
    with pytest.raises(InvalidReferenceError, match=r"field 'meta' is not valid JSON"):
        load_file(_corrupt(tmp_path, meta=np.array("{not json")))
    meta["duration_s"] = 1.0
    meta["robot"] = "spot"
    with pytest.raises(InvalidReferenceError, match=r"field 'meta.robot' unknown robot 'spot'"):
        load_file(_corrupt(tmp_path, meta=np.array(json.dumps(meta))))


def test_missing_key_and_garbage_file(tmp_path):
    arrays = make_reference().to_npz_dict()
    del arrays["foot_pos"]
    np.savez(tmp_path / "nofoot.npz", **arrays)
    with pytest.raises(InvalidReferenceError, match=r"nofoot\.npz: field 'foot_pos' is missing"):
        load_file(tmp_path / "nofoot.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip file")
    with pytest.raises(
        InvalidReferenceError, match=r"junk\.npz: field '<file>' cannot be read as \.npz"
    ):
        load_file(tmp_path / "junk.npz")


def test_go2w_reference_must_have_wheel_velocities():
    ref = make_reference("go2w")
    with pytest.raises(
        InvalidReferenceError, match=r"field 'wheel_vel' is missing; robot 'go2w' has 4 wheels"
    ):
        Reference(
            base_pos=ref.base_pos,
            base_quat=ref.base_quat,
            joint_pos=ref.joint_pos,
            foot_pos=ref.foot_pos,
            contacts=ref.contacts,
            meta=ref.meta,
        )


def test_turning_cycle_velocities_are_continuous_at_the_seam():
    """A cyclic reference that turns: frame 0 and frame T get their own, rotated, velocities."""
    from mimic_envs.envs.synthetic import trot_reference

    ref = trot_reference("go2", speed=0.5, yaw_rate=1.0, duration=0.5)
    _, dyaw = ref.cycle_offset
    assert dyaw == pytest.approx(0.5, abs=1e-6)
    v0, v_end = ref.base_lin_vel[0, :2], ref.base_lin_vel[-1, :2]
    np.testing.assert_allclose(v0, [0.5, 0.0], atol=0.01)
    np.testing.assert_allclose(v_end, 0.5 * np.array([np.cos(dyaw), np.sin(dyaw)]), atol=0.01)
    # both ends agree with their neighbours (no jump at the seam)
    np.testing.assert_allclose(ref.base_lin_vel[1, :2], v0, atol=0.02)
    np.testing.assert_allclose(ref.base_lin_vel[-2, :2], v_end, atol=0.02)
