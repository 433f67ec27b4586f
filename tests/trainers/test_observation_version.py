"""A Mimic student trained on an older student observation (same size, another meaning) is
refused when loaded; teachers, Eureka policies and current students are not."""

import json

import pytest

from mimic_envs.envs.observations import OBSERVATION_VERSION
from mimic_envs.trainers import load_policy
from mimic_envs.trainers.base import check_observation_version, write_policy_info


def _info(**extra):
    return {"trainer": "dagger", "env_id": "MimicGo2-Trot-v0", "obs_mode": "student", **extra}


def test_an_unversioned_mimic_student_is_refused_with_the_fix(tmp_path):
    (tmp_path / "policy.json").write_text(json.dumps(_info()))
    with pytest.raises(ValueError, match=r"observation version 1 .*distil it again"):
        load_policy(tmp_path)


def test_current_students_teachers_and_eureka_policies_pass(tmp_path):
    check_observation_version(_info(observation_version=OBSERVATION_VERSION), tmp_path)
    check_observation_version(_info(obs_mode="teacher"), tmp_path)
    check_observation_version(_info(env_id="EurekaGo2-Trot-v0"), tmp_path)


def test_policy_json_records_the_observation_version(tmp_path):
    write_policy_info(tmp_path, "dagger", "MimicGo2-Trot-v0", "student")
    info = json.loads((tmp_path / "policy.json").read_text())
    assert info["observation_version"] == OBSERVATION_VERSION


def test_an_old_format_checkpoint_file_says_it_cannot_be_loaded(tmp_path):
    ckpt = tmp_path / "checkpoints" / "step_512.zip"
    ckpt.parent.mkdir()
    ckpt.write_bytes(b"PK")
    with pytest.raises(FileNotFoundError, match="checkpoint of the old format"):
        load_policy(ckpt)
