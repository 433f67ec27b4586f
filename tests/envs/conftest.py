"""Fixtures for the env tests: synthetic references for both robots, saved to a temp folder.

The built-in reference files may not exist yet, so every env test runs on procedural
references (:mod:`mimic_envs.envs.synthetic`): a cyclic trot travelling forward at 0.3 m/s
(joint angles from the analytic leg IK, end effectors from FK, contacts from foot height), a
turning trot (its root offset per cycle includes a yaw), and a non-cyclic crouch.
"""

from __future__ import annotations

import os
import tempfile

# Registration scans $MIMIC_HOME at `import mimic_envs`: point it at an empty folder first so
# that the user's own references never leak into these tests (the per-test fixture in
# tests/conftest.py isolates each test again).
os.environ["MIMIC_HOME"] = tempfile.mkdtemp(prefix="mimic_home_envs_")
os.environ.setdefault("MUJOCO_GL", "egl")

from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from mimic_envs.envs import MimicEnv
from mimic_envs.envs.synthetic import crouch_reference, trot_reference
from mimic_envs.references import Reference, write_npz_atomic

ROBOTS = ("go2", "go2w")


def _synthetic() -> dict[str, Reference]:
    refs = {}
    for robot in ROBOTS:
        refs[f"{robot}_trot"] = trot_reference(robot)
        refs[f"{robot}_crouch"] = crouch_reference(robot)
    refs["go2_turn"] = trot_reference("go2", yaw_rate=0.8, skill="SynthTurn")
    return refs


@pytest.fixture(scope="session")
def references() -> dict[str, Reference]:
    """Synthetic references by name: ``go2_trot``, ``go2w_trot``, ``go2_crouch``, ..."""
    return _synthetic()


@pytest.fixture(scope="session")
def ref_paths(
    tmp_path_factory: pytest.TempPathFactory, references: dict[str, Reference]
) -> dict[str, Path]:
    """The synthetic references saved as ``.npz`` files (for ``reference=PATH``)."""
    folder = tmp_path_factory.mktemp("synthetic_refs")
    return {k: write_npz_atomic(r, folder / f"{k}.npz") for k, r in references.items()}


@pytest.fixture
def make_env(ref_paths: dict[str, Path]) -> Iterator[Callable[..., MimicEnv]]:
    """Factory ``make_env(name="go2_trot", **kwargs)`` that closes every env it made."""
    made: list[MimicEnv] = []

    def factory(name: str = "go2_trot", **kwargs) -> MimicEnv:
        env = MimicEnv(reference=ref_paths[name], **kwargs)
        made.append(env)
        return env

    yield factory
    for env in made:
        env.close()
