"""`GoalObservation`: the student's goal block built from the reference and the constants alone
(what an export gives a robot) equals the env's, step by step, on cyclic and non-cyclic
references of both robots."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import mimic_envs  # noqa: F401  (registers the env ids)
from mimic_envs import references
from mimic_envs.envs.observations import compute_pool
from mimic_envs.evaluation import NOMINAL_TERMINATION
from mimic_envs.goal_observation import GOAL_CHANNELS, GoalObservation, LegKinematics
from mimic_envs.robots import load as load_robot

STEPS = 200


def non_cyclic_go2_trot(folder) -> str:
    """The Go2 Trot played once (non-cyclic), as a file for MimicGo2-Custom-v0."""
    ref = references.load("go2", "Trot").with_meta(cyclic=False, skill="OnceTrot")
    path = folder / "once_trot.npz"
    references.write_npz_atomic(ref, path)
    return str(path)


def env_goal(env) -> np.ndarray:
    """The env's own float64 goal block of robot 0 (its observation pool, before float32)."""
    core = env.unwrapped.core
    state = core.state(slice(None), core.last_action)
    pool = compute_pool(state, core.layouts)[0]
    return np.concatenate([pool[core.layouts.pool[n]] for n in GOAL_CHANNELS])


def compare(env_id: str, init_phase: str = "zero", **kwargs) -> tuple[int, int]:
    """Drive ``env_id`` with random actions for :data:`STEPS` steps; assert the goal block of
    every observation; returns (steps compared, episodes)."""
    env = gym.make(f"mimic_envs:{env_id}", obs_mode="student", reference__init_phase=init_phase,
                   **NOMINAL_TERMINATION, **kwargs)  # fmt: skip
    u = env.unwrapped
    goal = GoalObservation(u.reference, LegKinematics.of(u.robot_spec), u.dt)
    block = slice(u.obs_layout[GOAL_CHANNELS[0]].start, u.obs_layout[GOAL_CHANNELS[-1]].stop)
    # the leg joint angles by name, as a robot maps them (qpos interleaves the Go2-W wheels)
    legs = [int(u.model.joint(name).qposadr[0]) for name in u.robot_spec.joint_names]
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    start, t, episodes = int(u.core.index[0]), 0, 1
    for _ in range(STEPS):
        mine = goal(t, u.data.qpos[legs], start_row=start)
        np.testing.assert_allclose(mine, env_goal(env), rtol=0, atol=1e-12)
        np.testing.assert_allclose(mine.astype(np.float32), obs[block], rtol=0, atol=0)
        obs, _, term, trunc, _ = env.step(rng.uniform(-0.3, 0.3, env.action_space.shape))
        t += 1
        if term or trunc:
            obs, _ = env.reset()
            start, t, episodes = int(u.core.index[0]), 0, episodes + 1
    env.close()
    return STEPS, episodes


@pytest.mark.parametrize("env_id", ["MimicGo2-Trot-v0", "MimicGo2W-Trot-v0"])
def test_cyclic_goal_equals_the_env(env_id):
    compare(env_id)


def test_cyclic_goal_from_a_random_start_row():
    compare("MimicGo2W-Trot-v0", init_phase="random")


def test_non_cyclic_goal_equals_the_env_through_the_end():
    _, episodes = compare("MimicGo2W-FrontFlip-v0")
    assert episodes >= 2  # the flip (83 steps) ended at least once: the clamp at its end


def test_non_cyclic_go2_goal_equals_the_env(tmp_path):
    compare("MimicGo2-Custom-v0", reference=non_cyclic_go2_trot(tmp_path))


def test_rows_wrap_on_cyclic_and_clamp_on_non_cyclic_references():
    trot, flip = references.load("go2w", "Trot"), references.load("go2w", "FrontFlip")
    spec = LegKinematics.of(load_robot("go2w"))
    cyc, once = GoalObservation(trot, spec, 0.02), GoalObservation(flip, spec, 0.02)
    n = cyc.num_steps
    assert [cyc.row(t) for t in (0, n - 2, n - 1, n)] == [1, n - 1, 0, 1]
    m = once.num_steps
    assert [once.row(t) for t in (0, m - 2, m - 1, m, m + 5)] == [1, m - 1, m, m, m]
    assert once.time_scale != 1.0  # 1.65 s is not a whole number of 20 ms steps


def test_joint_pos_must_be_the_12_leg_angles():
    goal = GoalObservation(
        references.load("go2w", "Trot"), LegKinematics.of(load_robot("go2w")), 0.02
    )
    with pytest.raises(ValueError, match=r"12 measured leg joint angles .* got shape \(16,\)"):
        goal(0, np.zeros(16))  # Go2-W's joint_order has the wheels too
