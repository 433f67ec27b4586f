"""The Euler helpers that trajectory programs carry stay those of mimic_envs.ground.rotations."""

from __future__ import annotations

import numpy as np

from mimic_envs.ground import rotations
from reference_gen.keyframes import interpolation


def test_program_euler_helpers_match_the_rotations_module():
    rng = np.random.default_rng(0)
    rpy = rng.uniform([-np.pi, -np.pi / 2, -np.pi], [np.pi, np.pi / 2, np.pi], (200, 3))
    q = interpolation.quat_from_rpy(rpy)
    np.testing.assert_allclose(q, rotations.quat_from_euler(rpy), atol=1e-12)
    np.testing.assert_allclose(interpolation.quat_to_rpy(q), rotations.quat_to_euler(q), atol=1e-12)
