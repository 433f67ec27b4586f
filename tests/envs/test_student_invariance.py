"""The student observation is deployable: it does not see the base's world position or heading.

A real Go2 knows neither where it stands in the world nor its heading relative to the
reference; the student's channels must be computable without them. Moving the robot in x / y,
or turning it about the world z axis, after a reset must leave every student channel
(history included) as it was, to float32 rounding; the teacher's world-frame channels move.
"""

from __future__ import annotations

import numpy as np
import pytest

from mimic_envs.ground import rotations

STEPS = 4
HISTORY = 3  # shorter than STEPS: the compared history holds frames of moved steps only


def _rollout(env, move) -> list[dict[str, np.ndarray]]:
    """Dict observations of ``STEPS`` zero-action steps after ``move(data)`` at reset."""
    env.reset(seed=0, options={"phase": 0.0})
    move(env.unwrapped.data)
    out = []
    for _ in range(STEPS):
        obs, _, terminated, truncated, _ = env.step(np.zeros(env.action_space.shape))
        assert not (terminated or truncated)
        out.append(obs)
    return out


def _shift(data) -> None:
    data.qpos[0] += 0.3
    data.qpos[1] -= 0.2


def _turn(data, yaw: float = 0.5) -> None:
    """The whole robot turned by ``yaw`` about the world z axis through its base."""
    qz = rotations.quat_from_yaw(np.array(yaw))
    data.qpos[3:7] = rotations.quat_mul(qz, data.qpos[3:7].copy())
    data.qvel[0:3] = rotations.rot_z(yaw) @ data.qvel[0:3]  # world frame; angular is body


@pytest.mark.parametrize("robot", ["go2", "go2w"])
@pytest.mark.parametrize("move", [_shift, _turn], ids=["shift_xy", "turn_yaw"])
def test_the_student_observation_ignores_world_position_and_heading(make_env, robot, move):
    env = make_env(f"{robot}_trot", obs_mode="dict", observation__history_length=HISTORY)
    nominal = _rollout(env, lambda data: None)
    moved = _rollout(env, move)
    layout = env.unwrapped.obs_layout["student"]
    for step, (a, b) in enumerate(zip(nominal, moved, strict=True)):
        for name, sl in layout.items():
            np.testing.assert_allclose(
                b["student"][sl], a["student"][sl], atol=1e-4, err_msg=f"{name}, step {step}"
            )
    teacher = env.unwrapped.obs_layout["teacher"]
    world = "goal/root_pos_error" if move is _shift else "proprio/root_quat"
    change = moved[0]["teacher"][teacher[world]] - nominal[0]["teacher"][teacher[world]]
    assert np.abs(change).max() > 0.1  # the teacher does see it


def test_the_student_end_effector_error_is_in_each_own_base_frame(make_env):
    """goal/ee_error_body = the reference's end effectors in the reference base frame minus the
    robot's in its base frame; the teacher's goal/ee_error is the world-frame error."""
    env = make_env("go2w_trot", obs_mode="dict")
    env.reset(seed=0)
    obs, *_ = env.step(np.zeros(16))
    u, spec = env.unwrapped, env.unwrapped.robot_spec
    d = u.data
    rot = d.xmat[1].reshape(3, 3)
    target = u.reference_target(offset=1)
    ee = np.array([d.site(n).xpos for n in spec.end_effector_sites])
    q_ref = np.broadcast_to(target["base_quat"], (4, 4))
    ref_body = rotations.quat_rotate_inverse(q_ref, target["ee_pos"] - target["base_pos"])
    expected = ref_body - (ee - d.qpos[:3]) @ rot
    s, ls = obs["student"], u.obs_layout["student"]
    np.testing.assert_allclose(
        s[ls["goal/ee_error_body"]].reshape(4, 3), expected, rtol=1e-5, atol=1e-6
    )
    assert "goal/ee_error" not in ls and "goal/ee_error_body" not in u.obs_layout["teacher"]
