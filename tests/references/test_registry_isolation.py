"""The registry hands out objects the caller owns, a save is an env id at once, errors say
which key or folder is wrong."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import NameNotFound
from test_reference import make_reference

import mimic_envs  # noqa: F401  (registers the Mimic ids, as any user's import does)
from mimic_envs import references
from mimic_envs.envs.registration import eureka_reward_path
from mimic_envs.references import InvalidReferenceError, ReferenceExistsError


@pytest.fixture
def drop_ids():
    """Ids a test registered are removed afterwards: the gym registry is the process's."""
    ids: list[str] = []
    yield ids
    for id_ in ids:
        gym.registry.pop(id_, None)


# ------------------------------------------------------------------- 1. load hands out copies
def test_editing_a_loaded_reference_leaks_nowhere():
    ref = references.load("go2", "Trot")
    duration = ref.duration_s
    with pytest.raises(TypeError, match="read-only"):
        ref.meta["duration_s"] = 99.0
    ref.meta["unit_tests"]["passed"] = "edited"  # a nested value: this copy only
    again = references.load("go2", "Trot")
    assert again is not ref
    assert again.duration_s == duration and again.skill == "Trot"
    assert again.meta.get("unit_tests", {}).get("passed") != "edited"
    entry = next(e for e in references.list_references("go2") if e.skill == "Trot")
    assert entry.duration_s == duration and entry.error is None
    env = gym.make("MimicGo2-Trot-v0")
    try:
        assert env.unwrapped.reference.duration_s == duration
    finally:
        env.close()


def test_loaded_arrays_are_read_only_and_private():
    ref = references.load("go2w", "FrontFlip")
    for arr in (ref.joint_pos, ref.base_pos, ref.joint_vel, ref.base_lin_vel):
        assert not arr.flags.writeable
        with pytest.raises(ValueError, match="read-only"):
            arr[0] = 1.0
    before = references.load("go2w", "FrontFlip").joint_pos.copy()
    ref.joint_pos.setflags(write=True)  # even forcing it open changes only this copy
    ref.joint_pos[:] = 0.0
    np.testing.assert_array_equal(references.load("go2w", "FrontFlip").joint_pos, before)


def test_copy_is_independent_and_equal():
    ref = make_reference()
    dup = ref.copy()
    assert dup.meta == ref.meta and dup.meta is not ref.meta
    np.testing.assert_array_equal(dup.joint_vel, ref.joint_vel)
    r = make_reference().with_meta(extra={"a": [1]})
    d = r.copy()
    d.meta["extra"]["a"].append(2)
    assert r.meta["extra"] == {"a": [1]}


# --------------------------------------------------------------- 2. a save is an env id at once
def test_save_is_an_env_id_at_once_and_remove_unregisters_it(drop_ids):
    drop_ids += ["MimicGo2-MyTrot-v0", "EurekaGo2-MyTrot-v0"]
    references.save(references.load("go2", "Trot").with_meta(skill="MyTrot"))
    env = gym.make("MimicGo2-MyTrot-v0")
    try:
        assert env.unwrapped.reference.skill == "MyTrot"
    finally:
        env.close()
    assert "EurekaGo2-MyTrot-v0" not in gym.registry  # no reward program registered for it
    references.remove("go2", "MyTrot")
    assert "MimicGo2-MyTrot-v0" not in gym.registry
    with pytest.raises(NameNotFound):
        gym.make("MimicGo2-MyTrot-v0")


def test_a_saved_skill_with_a_reward_program_gets_its_eureka_id(drop_ids):
    drop_ids += ["MimicGo2-MyTrot-v0", "EurekaGo2-MyTrot-v0"]
    reward = eureka_reward_path("go2", "MyTrot")
    reward.parent.mkdir(parents=True)
    reward.write_text("def compute_reward(s):\n    return 0.0\n")
    references.save(references.load("go2", "Trot").with_meta(skill="MyTrot"))
    assert gym.registry["EurekaGo2-MyTrot-v0"].kwargs == {"robot": "go2", "skill": "MyTrot"}
    references.remove("go2", "MyTrot")
    assert "EurekaGo2-MyTrot-v0" not in gym.registry


def test_removing_a_shadow_keeps_the_builtin_ids():
    references.save(make_reference(skill="Trot"), overwrite=True)
    references.remove("go2", "Trot")
    assert "MimicGo2-Trot-v0" in gym.registry and "EurekaGo2-Trot-v0" in gym.registry
    assert references.load("go2", "Trot").source == str(references.BUILTIN_DIR / "go2/Trot.npz")


def test_saving_into_another_folder_registers_nothing(tmp_path):
    references.save(make_reference(skill="Elsewhere"), folder=tmp_path)
    assert "MimicGo2-Elsewhere-v0" not in gym.registry


# ----------------------------------------- 3. a built-in name is refused only in the registry
def test_builtin_name_can_be_saved_into_another_folder(tmp_path, isolated_mimic_home):
    path = references.save(make_reference(skill="Sway"), skill="Trot", folder=tmp_path)
    assert path == tmp_path / "go2" / "Trot.npz" and references.load_file(path).skill == "Trot"
    with pytest.raises(ReferenceExistsError, match=r"already exists at .*Trot\.npz"):
        references.save(make_reference(), skill="Trot", folder=tmp_path)  # that folder's own
    user = isolated_mimic_home / "references"
    for folder in (None, user):  # the user registry, named or not: it would shadow
        with pytest.raises(ReferenceExistsError, match="go2/Trot already exists"):
            references.save(make_reference(), skill="Trot", folder=folder)


# ------------------------------------------------------------------- 4. one-line clear errors
def test_meta_that_json_cannot_store_is_refused_by_key():
    with pytest.raises(InvalidReferenceError, match=r"field 'meta\.foo' is of type object"):
        make_reference().with_meta(foo=object())
    with pytest.raises(InvalidReferenceError, match=r"'meta\.a\.b\[1\]' is of type set"):
        make_reference().with_meta(a={"b": [1, {2}]})
    ok = make_reference().with_meta(arr=np.arange(3), n=np.float32(1.5))  # converted on save
    assert ok.to_npz_dict()["meta"].item().count("arr") == 1
    ref = make_reference().with_meta(extra={})
    ref.meta["extra"]["foo"] = object()  # set after construction: the save names the key
    with pytest.raises(TypeError, match=r"meta\.extra\.foo is of type object"):
        references.save(ref)


def test_a_file_as_mimic_home_or_folder_is_named(tmp_path, monkeypatch):
    afile = tmp_path / "afile"
    afile.write_text("")
    monkeypatch.setenv("MIMIC_HOME", str(afile))
    with pytest.raises(NotADirectoryError, match=rf"MIMIC_HOME={afile} is a file, not a folder"):
        references.save(make_reference())
    with pytest.raises(NotADirectoryError, match=rf"folder='{afile}' is a file, not a folder"):
        references.save(make_reference(), folder=afile)
    with pytest.raises(NotADirectoryError, match=rf"{afile} is a file, not a folder"):
        references.write_npz_atomic(make_reference(), afile / "go2" / "Sway.npz")
