"""The registry of best reward programs: where they live, atomic writes, no silent overwrite."""

from __future__ import annotations

import json

import pytest

from reference_gen.eureka.human_rewards import human_reward
from reference_gen.eureka.registered import (
    RewardExistsError,
    eureka_dir,
    register_reward,
    registered_meta,
    registered_reward,
)


def test_register_then_find_under_the_user_folder(isolated_mimic_home):
    assert registered_reward("go2", "Trot") is None
    source = human_reward("go2", "Trot")
    path = register_reward("Go2", "Trot", source, {"fitness": 1.5})
    assert path == isolated_mimic_home / "eureka" / "go2" / "Trot" / "reward.py"
    assert eureka_dir() == isolated_mimic_home / "eureka"
    assert registered_reward("go2", "Trot") == path
    assert path.read_text() == source
    meta = registered_meta("go2", "Trot")
    assert meta["fitness"] == 1.5 and meta["robot"] == "go2" and meta["skill"] == "Trot"
    # the same program again: nothing changes
    assert register_reward("go2", "Trot", source, {"fitness": 9.0}) == path
    assert registered_meta("go2", "Trot")["fitness"] == 1.5


def test_a_different_program_needs_replace_and_the_old_one_is_kept():
    first = human_reward("go2", "Trot")
    second = first.replace("TARGET_SPEED = 0.6", "TARGET_SPEED = 0.7")
    path = register_reward("go2", "Trot", first, {"n": 1})
    with pytest.raises(RewardExistsError, match="replace=True"):
        register_reward("go2", "Trot", second, {"n": 2})
    assert path.read_text() == first
    register_reward("go2", "Trot", second, {"n": 2}, replace=True)
    third = first.replace("TARGET_SPEED = 0.6", "TARGET_SPEED = 0.8")
    register_reward("go2", "Trot", third, {"n": 3}, replace=True)
    folder = path.parent
    assert path.read_text() == third
    assert (folder / "reward.1.py").read_text() == first
    assert (folder / "reward.2.py").read_text() == second
    assert json.loads((folder / "meta.1.json").read_text())["n"] == 1
    assert registered_meta("go2", "Trot")["backup_of_previous"] == 2
    assert not [p for p in folder.iterdir() if p.name.endswith(".tmp")]


def test_bad_names_and_bad_programs_are_refused():
    with pytest.raises(ValueError, match="CamelCase"):
        register_reward("go2", "front_flip", human_reward("go2", "Trot"))
    with pytest.raises(ValueError, match="unknown robot"):
        registered_reward("spot", "Trot")
    with pytest.raises(ValueError, match="open"):
        register_reward("go2", "Trot", "def compute_reward(s):\n    open('x')\n")
    assert registered_reward("go2", "Trot") is None


def test_a_user_skill_gets_its_eureka_id_once_a_program_is_registered():
    import gymnasium as gym

    from mimic_envs import references

    assert "EurekaGo2-MyTrot-v0" not in gym.registry
    references.save(references.load("go2", "Trot").with_meta(skill="MyTrot"))
    from mimic_envs.envs.registration import register_envs

    try:
        register_envs()
        assert "MimicGo2-MyTrot-v0" in gym.registry and "EurekaGo2-MyTrot-v0" not in gym.registry
        register_reward("go2", "MyTrot", human_reward("go2", "Trot"))
        assert "EurekaGo2-MyTrot-v0" in gym.registry
    finally:  # the registry is the process's: leave it as the other tests expect it
        for id_ in ("MimicGo2-MyTrot-v0", "EurekaGo2-MyTrot-v0"):
            gym.registry.pop(id_, None)
