"""Env ids: registration from the reference registry, and a smoke test of every id."""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

import mimic_envs
from mimic_envs import references
from mimic_envs.envs import MimicEnv, register_envs, registered_ids
from mimic_envs.references import ReferenceNotFoundError

REGISTERED = registered_ids()  # whatever the registry holds at collection time


def _smoke(env: gym.Env) -> None:
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    env.action_space.seed(0)
    for _ in range(5):
        obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        assert np.isfinite(obs).all() and np.isfinite(reward)
        if terminated or truncated:
            env.reset()


@pytest.mark.filterwarnings(r"ignore:.*observation space (minimum|maximum) value is")
@pytest.mark.parametrize("env_id", REGISTERED)
def test_every_registered_id(env_id):
    from gymnasium.utils.env_checker import check_env

    env = gym.make(env_id)
    try:
        check_env(env.unwrapped, skip_render_check=True)
        _smoke(env)
    finally:
        env.close()


@pytest.mark.parametrize("robot", ["go2", "go2w"])
def test_custom_ids(ref_paths, robot):
    name = "Go2W" if robot == "go2w" else "Go2"
    path = str(ref_paths[f"{robot}_trot"])
    for env_id in (f"Mimic{name}-Custom-v0", f"mimic_envs:Mimic{name}-Custom-v0"):
        env = gym.make(env_id, reference=path, obs_mode="student")
        try:
            _smoke(env)
            assert env.unwrapped.robot_spec.name == robot
        finally:
            env.close()
    with pytest.raises(ValueError, match=r"reference=PATH"):
        gym.make(f"Mimic{name}-Custom-v0")
    other = "go2" if robot == "go2w" else "go2w"
    with pytest.raises(ValueError, match="is for robot"):
        gym.make(f"Mimic{name}-Custom-v0", reference=str(ref_paths[f"{other}_trot"]))


def test_saved_reference_becomes_an_id(isolated_mimic_home, references):
    references_mod = references  # the fixture's dict of synthetic references
    from mimic_envs import references as registry

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        registry.save(references_mod["go2_trot"].with_meta(skill="SavedTrot"))
        assert "MimicGo2-SavedTrot-v0" in gym.registry  # registered by the save itself
        assert register_envs() == []  # idempotent, no "overriding" warning
    env = gym.make("MimicGo2-SavedTrot-v0")
    _smoke(env)
    env.close()


def test_saved_reference_is_an_id_in_a_new_process(isolated_mimic_home, references):
    from mimic_envs import references as registry

    registry.save(references["go2w_trot"].with_meta(skill="FreshTrot"))
    code = (
        "import gymnasium as gym\n"
        "env = gym.make('mimic_envs:MimicGo2W-FreshTrot-v0')\n"
        "obs, _ = env.reset(seed=0)\n"
        "import mimic_envs\n"
        "env2 = gym.make('MimicGo2W-FreshTrot-v0', obs_mode='dict')\n"
        "print(obs.shape, sorted(env2.observation_space.spaces))\n"
    )
    env = {**os.environ, "MIMIC_HOME": str(isolated_mimic_home), "MUJOCO_GL": "egl"}
    out = subprocess.run(
        [sys.executable, "-W", "error::UserWarning", "-c", code],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    assert "(203,) ['privileged', 'student', 'teacher']" in out.stdout


def test_reimport_does_not_warn():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        importlib.reload(mimic_envs)
        register_envs()


def test_unknown_skill_lists_the_known_ones(isolated_mimic_home, references):
    from mimic_envs import references as registry

    registry.save(references["go2_trot"].with_meta(skill="KnownTrot"))
    with pytest.raises(
        ReferenceNotFoundError, match=r"no reference 'NoSuchSkill'.*known: .*KnownTrot"
    ):
        MimicEnv(robot="go2", skill="NoSuchSkill")
    env = MimicEnv(robot="Go2", skill="KnownTrot")
    assert env.reference.skill == "KnownTrot"
    with pytest.raises(ValueError, match="needs robot="):
        MimicEnv(skill="KnownTrot")


def test_env_accepts_a_reference_object(references):
    env = MimicEnv(reference=references["go2w_trot"])
    assert env.robot_spec.name == "go2w" and env.action_space.shape == (16,)


BUILTIN_FILES = sorted(references.BUILTIN_DIR.glob("*/*.npz"))


def test_every_builtin_file_is_valid_and_registered():
    """Each shipped file is listed without an error and is an env id, so the smoke test of every
    id above runs it (an invalid file would silently drop out of ``include_invalid=False``)."""
    on_disk = {(p.parent.name, p.stem) for p in BUILTIN_FILES}
    assert {("go2", "Trot"), ("go2", "Bound"), ("go2w", "FrontFlip")} <= on_disk
    listed = {(e.robot, e.skill): e for e in references.list_references() if e.source == "builtin"}
    assert listed.keys() == on_disk
    assert {k: e.error for k, e in listed.items() if e.error is not None} == {}
    valid = {(e.robot, e.skill) for e in references.list_references(include_invalid=False)}
    assert on_disk <= valid
    builtin_ids = {references.env_id(robot, skill) for robot, skill in on_disk}
    assert builtin_ids <= set(registered_ids())
    assert builtin_ids <= set(REGISTERED)  # the parametrisation of test_every_registered_id
    assert {"MimicGo2-Custom-v0", "MimicGo2W-Custom-v0"} <= set(registered_ids(include_custom=True))


def test_an_invalid_builtin_is_listed_with_its_error(tmp_path, monkeypatch):
    """What the test above relies on: a broken shipped file shows up as an error entry (and
    drops out of the valid ones), it does not vanish from the listing."""
    import shutil

    from mimic_envs.references import registry

    fake = tmp_path / "data"
    shutil.copytree(references.BUILTIN_DIR / "go2", fake / "go2")
    (fake / "go2" / "Trot.npz").write_bytes(b"not a zip")
    monkeypatch.setattr(registry, "BUILTIN_DIR", fake)
    entries = {e.skill: e for e in references.list_references("go2")}
    assert entries["Trot"].error and "Trot.npz" in entries["Trot"].error
    assert entries["Bound"].error is None
    assert [e.skill for e in references.list_references("go2", include_invalid=False)] == ["Bound"]
