"""Fixtures of the trainer tests: a small cyclic Go2 reference saved as an ``.npz`` file."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mimic_envs.ground import rotations
from mimic_envs.references import Reference, write_npz_atomic
from mimic_envs.robots import load as load_robot
from mimic_envs.robots.kinematics import leg_fk


def sway_reference(frames: int = 51, duration_s: float = 1.0) -> Reference:
    """A 1 s cyclic Go2 reference: the base creeps forward and bobs while the thighs swing."""
    spec = load_robot("go2")
    t = np.linspace(0.0, 1.0, frames)
    wave = np.sin(2 * np.pi * t)
    base_pos = np.stack([0.1 * t, 0.01 * wave, spec.standing_height - 0.015 * np.sin(np.pi * t)], 1)
    quat = rotations.quat_from_euler(np.stack([0.03 * wave, 0.05 * wave, np.zeros(frames)], 1))
    joints = np.tile(spec.default_pose, (frames, 1))
    joints[:, 1::3] += 0.15 * wave[:, None]  # thighs
    feet = rotations.quat_rotate(quat[:, None, :], leg_fk(spec, joints)) + base_pos[:, None, :]
    return Reference(
        base_pos=base_pos,
        base_quat=quat,
        joint_pos=joints,
        wheel_vel=None,
        foot_pos=feet,
        contacts=np.ones((frames, 4), dtype=bool),
        meta={
            "robot": "go2",
            "skill": "TrainerSway",
            "duration_s": duration_s,
            "cyclic": True,
            "aerial": False,
            "prompt": "sway in place",
            "generator": "tests/trainers",
        },
    )


@pytest.fixture(scope="session")
def reference_path(tmp_path_factory) -> Path:
    """Path of the saved :func:`sway_reference` (for ``gym.make(ENV_ID, reference=...)``)."""
    return write_npz_atomic(sway_reference(), tmp_path_factory.mktemp("refs") / "sway.npz")
