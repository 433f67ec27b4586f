"""What a writer killed outright leaves beside a policy folder is tidied by the next write,
and a previous policy caught between the swap's two renames is put back, never lost."""

import os
import time

import pytest

from mimic_envs.trainers.policy_folder_writer import (
    STALE_AFTER_S,
    recover_policy_folder,
    write_policy_folder,
)
from mimic_envs.trainers.policy_records import POLICY_FILE


def _policy(folder, text):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "model.bin").write_text(text)
    (folder / POLICY_FILE).write_text("{}")


def _age(path, seconds):
    t = time.time() - seconds
    os.utime(path, (t, t))


def test_a_swap_killed_between_its_renames_gets_the_old_policy_back(tmp_path):
    _policy(tmp_path / ".policy.old-abc123", "previous")  # policy/ itself is gone
    assert recover_policy_folder(tmp_path / "policy") == tmp_path / ".policy.old-abc123"
    assert (tmp_path / "policy" / "model.bin").read_text() == "previous"
    assert not (tmp_path / ".policy.old-abc123").exists()


def test_the_next_write_tidies_leftovers_and_keeps_a_failed_writes_predecessor(tmp_path):
    _policy(tmp_path / ".policy.old-abc123", "previous")
    (tmp_path / ".policy.writing-dead").mkdir()
    _age(tmp_path / ".policy.writing-dead", STALE_AFTER_S + 60)

    def fails(folder):
        raise RuntimeError("the trainer broke")

    with pytest.raises(RuntimeError):
        write_policy_folder(tmp_path / "policy", fails)
    assert (tmp_path / "policy" / "model.bin").read_text() == "previous"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["policy"]


def test_recent_leftovers_may_be_a_running_write_and_stay(tmp_path):
    _policy(tmp_path / "policy", "current")
    (tmp_path / ".policy.writing-live").mkdir()
    (tmp_path / ".policy.old-old").mkdir()
    _age(tmp_path / ".policy.old-old", STALE_AFTER_S + 60)
    (tmp_path / ".other.writing-x").mkdir()
    _age(tmp_path / ".other.writing-x", STALE_AFTER_S + 60)
    assert recover_policy_folder(tmp_path / "policy") is None
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == [".other.writing-x", ".policy.writing-live", "policy"]
    assert (tmp_path / "policy" / "model.bin").read_text() == "current"


def test_an_incomplete_old_folder_is_not_put_back(tmp_path):
    (tmp_path / ".policy.old-abc").mkdir()  # no policy.json: not a policy
    assert recover_policy_folder(tmp_path / "policy") is None
    assert not (tmp_path / "policy").exists()
