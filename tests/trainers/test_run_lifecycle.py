"""A run folder's lifecycle: --overwrite moves the earlier run aside and back, every policy
folder is written whole, one process at a time trains in a folder (DIR/.lock), a folder of no
mimic run is never replaced, a corrupt latest checkpoint does not block a resume, and a full
disk names the file."""

from __future__ import annotations

import dataclasses
import errno
import fcntl
import io
import json
import os
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest

pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

from mimic_envs import trainers
from mimic_envs.ground.files import write_bytes_atomic
from mimic_envs.trainers.base import (
    POLICY_FILE,
    policy_folder,
    prepare_run_folder,
    replaced_runs,
    write_policy_folder,
)
from mimic_envs.trainers.ppo_config import PPOConfig
from mimic_envs.trainers.resume import checkpoint_problem, resume_point
from mimic_envs.trainers.run_folder import LOCK_FILE, RunFolder

ENV_ID = "MimicGo2-Trot-v0"
TINY = {"num_envs": 4, "num_steps": 16, "minibatch_size": 32, "update_epochs": 1,
        "hidden_sizes": [16], "checkpoint_every": 64}  # fmt: skip


def _tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


@pytest.fixture(scope="module")
def earlier(tmp_path_factory) -> Path:
    """A finished sb3-ppo run of 128 steps with checkpoints step_64 and step_128."""
    out = tmp_path_factory.mktemp("earlier") / "run"
    trainer = trainers.get_trainer("sb3-ppo")
    trainer.train(ENV_ID, trainer.make_config(ENV_ID, TINY), out, steps=128,
                  env_kwargs={"randomize": False}, progress=False)  # fmt: skip
    return out


def _run(out: Path, **kwargs) -> RunFolder:
    cfg = dataclasses.replace(PPOConfig(), checkpoint_every=0)
    return RunFolder("x", ENV_ID, out, cfg, steps=10, progress=False, tensorboard=False,
                     **kwargs)  # fmt: skip


def _save(folder: Path, *_: object) -> None:
    (folder / "weights.bin").write_bytes(b"new")
    (folder / POLICY_FILE).write_text(json.dumps({"trainer": "x", "obs_mode": "teacher"}))


def test_a_finished_run_leaves_no_lock_and_no_replaced_folder(earlier):
    assert not (earlier / LOCK_FILE).exists() and replaced_runs(earlier) == []


def test_overwrite_moves_the_earlier_run_aside_and_back_on_failure(tmp_path, earlier, capsys):
    out = shutil.copytree(earlier, tmp_path / "run")
    (out / "notes.txt").write_text("mine")
    before = _tree(out)
    run = _run(out, overwrite=True).prepare()
    assert _tree(out) == before
    run.open()
    (aside,) = replaced_runs(out)
    assert f"aside to {aside}" in capsys.readouterr().err
    assert (aside / "checkpoints" / "step_128" / POLICY_FILE).is_file()
    assert (aside / "policy" / "model.zip").is_file() and (out / "notes.txt").is_file()
    run.failed()  # e.g. an error in the first update
    assert _tree(out) == before  # the earlier run is back, byte for byte; no .lock
    assert "the earlier run there is back" in capsys.readouterr().err


def test_the_replaced_run_goes_once_the_new_run_has_a_checkpoint(tmp_path, earlier):
    out = shutil.copytree(earlier, tmp_path / "run")
    run = _run(out, overwrite=True).start()
    save = run.policy_writer(_save)
    save(run.out_dir / "policy")  # not a checkpoint: the earlier run stays aside
    assert len(replaced_runs(out)) == 1
    save(run.checkpoint_folder(5))
    assert replaced_runs(out) == []
    run.failed()  # after a checkpoint: the new run stays
    assert (out / "checkpoints" / "step_5" / "weights.bin").read_bytes() == b"new"
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == ["step_5"]


def test_finish_deletes_the_replaced_run(tmp_path, earlier):
    out = shutil.copytree(earlier, tmp_path / "run")
    run = _run(out, overwrite=True).start()
    run.finish()
    assert replaced_runs(out) == [] and not (out / LOCK_FILE).exists()


def test_ctrl_c_before_the_first_update_puts_the_earlier_run_back(tmp_path, earlier):
    out = shutil.copytree(earlier, tmp_path / "run")
    before = _tree(out)
    run = _run(out, overwrite=True).start()
    stopped = run.interrupted(_save)
    assert "the earlier run there is back" in str(stopped)
    assert _tree(out) == before


def test_a_second_ctrl_c_save_keeps_an_intact_checkpoint(tmp_path):
    run = _run(tmp_path / "run").start()
    run.advance(8)
    run.update_done("snapshot", 8)
    calls = []

    def save(folder: Path, snapshot: object, steps: int) -> None:
        calls.append(folder)
        (folder / "weights.npz").write_bytes(_zip_bytes())
        info = {"trainer": "x", "obs_mode": "teacher", "env_steps": steps}
        (folder / POLICY_FILE).write_text(json.dumps(info))

    run.policy_writer(save)(run.checkpoint_folder(8), "snapshot", 8)  # the due checkpoint
    stopped = run.interrupted(save)
    assert len(calls) == 1  # step_8 held step 8, intact: not saved again
    assert (tmp_path / "run" / "policy" / "weights.npz").read_bytes() == _zip_bytes()
    assert "interrupted after 8 env steps" in str(stopped)
    assert not (tmp_path / "run" / LOCK_FILE).exists()


def _zip_bytes() -> bytes:
    """A tiny valid zip archive (what torch.save and np.savez write)."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        archive.writestr("a", "b")
    return buffer.getvalue()


def test_write_policy_folder_is_whole_or_nothing(tmp_path):
    target = tmp_path / "policy"
    write_policy_folder(target, _save)
    old = _tree(target)

    def failing(folder: Path) -> None:
        (folder / "weights.bin").write_bytes(b"half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_policy_folder(target, failing)
    assert _tree(target) == old and sorted(p.name for p in tmp_path.iterdir()) == ["policy"]
    with pytest.raises(ValueError, match=r"wrote no policy\.json"):
        write_policy_folder(target, lambda folder: (folder / "w").write_bytes(b""))

    def new(folder: Path) -> None:
        (folder / "other.bin").write_bytes(b"2")
        _save(folder)

    write_policy_folder(target, new)  # replaces the folder whole: no file of the old one stays
    assert sorted(_tree(target)) == ["other.bin", POLICY_FILE, "weights.bin"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["policy"]


def test_a_full_disk_names_the_file(tmp_path, monkeypatch):
    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "fsync", full)
    target = tmp_path / "policy" / POLICY_FILE
    with pytest.raises(OSError, match=f"No space left on device: '{target}'"):
        write_bytes_atomic(target, b"{}")

    def no_space(folder: Path) -> None:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    with pytest.raises(OSError, match=f"No space left on device: '{tmp_path / 'ckpt'}'"):
        write_policy_folder(tmp_path / "ckpt", no_space)


def test_a_folder_in_use_is_refused_naming_the_pid(tmp_path, earlier):
    out = shutil.copytree(earlier, tmp_path / "run")
    with open(out / LOCK_FILE, "w") as fh:  # another process's lock
        fh.write("4242\n")
        fh.flush()
        fcntl.flock(fh, fcntl.LOCK_EX)
        with pytest.raises(FileExistsError, match=r"in use by another run \(pid 4242\)"):
            _run(out, overwrite=True).prepare()
        with pytest.raises(FileExistsError, match=r"pid 4242"):
            _run(out, resumed_from=64).prepare()
    assert (out / "checkpoints" / "step_128").is_dir()


def test_a_stale_run_of_this_process_is_taken_over(tmp_path, earlier):
    out = shutil.copytree(earlier, tmp_path / "run")
    before = _tree(out)
    _run(out, overwrite=True).start()  # its train() raised and was caught: never told
    run = _run(out, overwrite=True).prepare()  # the stale one fails: the earlier run is back
    assert _tree(out) == before
    run.open().finish()


def test_overwrite_refuses_a_folder_of_no_mimic_run(tmp_path):
    (tmp_path / "tb").mkdir()
    (tmp_path / "config.json").write_text('{"lr": 0.1}')  # someone else's config
    with pytest.raises(FileExistsError, match=r"no config\.json of a mimic run"):
        prepare_run_folder(tmp_path, overwrite=True)
    with pytest.raises(FileExistsError, match=r"no config\.json of a mimic run"):
        _run(tmp_path, overwrite=True).prepare()
    assert (tmp_path / "tb").is_dir()


def test_overwrite_keeps_files_in_checkpoints_that_are_no_step(tmp_path, earlier):
    out = shutil.copytree(earlier, tmp_path / "run")
    (out / "checkpoints" / "best.zip").write_bytes(b"mine")
    _run(out, overwrite=True).start().finish()
    assert (out / "checkpoints" / "best.zip").read_bytes() == b"mine"
    assert not (out / "checkpoints" / "step_64").exists()


def test_a_killed_replacing_run_is_named_with_how_to_restore_it(tmp_path, earlier):
    out = shutil.copytree(earlier, tmp_path / "run")
    before = _tree(out)
    _run(out, overwrite=True).start()._release()  # then SIGKILL: nothing more runs
    (aside,) = replaced_runs(out)
    with pytest.raises(FileExistsError, match=f"holds {aside.name}/.*restore it with `cd ") as e:
        _run(out, overwrite=True).prepare()
    with pytest.raises(FileNotFoundError, match=f"{aside} holds the run an --overwrite replaced"):
        policy_folder(out)
    with pytest.raises(FileNotFoundError, match="restore it with"):
        resume_point(out, "x", ENV_ID, None)
    command = str(e.value).split("restore it with `")[1].split("`")[0]
    subprocess.run(["bash", "-c", command], check=True)
    assert _tree(out) == before


def test_resume_skips_a_corrupt_latest_checkpoint(tmp_path, earlier):
    out = shutil.copytree(earlier, tmp_path / "run")
    latest = out / "checkpoints" / "step_128" / "model.zip"
    latest.write_bytes(latest.read_bytes()[:100])  # torn
    shutil.rmtree(out / "policy")
    assert "model.zip is unreadable or corrupt" in checkpoint_problem(latest.parent)
    with pytest.warns(UserWarning, match=r"skipped 1 broken checkpoint.*step_128.*resuming from"):
        point = resume_point(out, "sb3-ppo", ENV_ID, 256)
    assert point.folder == out / "checkpoints" / "step_64" and point.trained_steps == 64


def test_a_failed_export_writes_none_of_its_files(tmp_path, earlier, monkeypatch):
    pytest.importorskip("onnx")
    from mimic_envs import export

    def no_space(path, payload, **kwargs):
        Path(path).write_text("{")  # a partial write, then the disk is full
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr(export, "write_json_atomic", no_space)
    with pytest.warns(UserWarning), pytest.raises(OSError, match="No space left"):
        export.export_policy(earlier, tmp_path / "out" / "p.onnx")
    assert list((tmp_path / "out").iterdir()) == []  # no p.onnx, reference, or temporary file


def test_video_is_written_whole_and_an_existing_one_refused(tmp_path, monkeypatch):
    pytest.importorskip("imageio")
    import numpy as np

    from mimic_cli.main import main
    from mimic_envs import video

    out = tmp_path / "v.gif"
    frames = [np.zeros((8, 8, 3), np.uint8)] * 2
    video.write_video(frames, out)
    old = out.read_bytes()
    with pytest.raises(FileExistsError, match="--overwrite"):
        video.check_video_path(out, "-o", overwrite=False)

    def broken(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("imageio.v2.mimsave", broken)
    with pytest.raises(KeyboardInterrupt):
        video.write_video(frames, out)
    assert out.read_bytes() == old and sorted(tmp_path.iterdir()) == [out]
    monkeypatch.undo()
    render = ["render", "Trot", "--robot", "go2", "-o", str(out), "--no-progress", "--width",
              "64", "--height", "48", "--loops", "1"]  # fmt: skip
    assert main(render) == 2 and out.read_bytes() == old
    assert main([*render, "--overwrite"]) == 0 and out.read_bytes() != old


SIZES = {
    "sb3-ppo": TINY,
    "torchrl-ppo": {**TINY, "obs_norm_steps": 64},
    "dagger": {"num_envs": 4, "rollout_steps": 16, "minibatch_size": 32, "bc_epochs": 1,
               "hidden_sizes": [16], "checkpoint_every": 64, "dataset_size": 1024},
}  # fmt: skip


@pytest.mark.parametrize("name", sorted(SIZES))
def test_each_trainer_writes_its_policy_folders_whole(tmp_path, earlier, monkeypatch, name):
    """Every checkpoint and policy/ goes through write_policy_folder (the trainers'
    ``@run.policy_writer``), and the run replaced with overwrite goes at the first checkpoint."""
    from mimic_envs.trainers import run_folder

    written: list[tuple[str, int]] = []
    write = run_folder.write_policy_folder

    def counting(target, fill):
        written.append((Path(target).name, len(replaced_runs(tmp_path / "run"))))
        return write(target, fill)

    monkeypatch.setattr(run_folder, "write_policy_folder", counting)
    out = shutil.copytree(earlier, tmp_path / "run")
    trainer = trainers.get_trainer(name)
    overrides = {**SIZES[name], **({"teacher": str(earlier)} if name == "dagger" else {})}
    trainer.train(ENV_ID, trainer.make_config(ENV_ID, overrides), out, steps=128,
                  env_kwargs={"randomize": False}, progress=False, overwrite=True)  # fmt: skip
    assert [n for n, _ in written] == ["step_64", "step_128", "policy"]
    assert [aside for _, aside in written] == [1, 0, 0]  # aside until step_64 is in
    assert not list(out.rglob(".*writing-*")) and replaced_runs(out) == []


@pytest.mark.parametrize("name", ["sb3-ppo", "torchrl-ppo"])
def test_resume_with_overwrite_is_refused(tmp_path, earlier, monkeypatch, name):
    """Refused before the run folder is read (the trainers pass overwrite to run_arguments)."""
    from mimic_envs.trainers import resume
    from mimic_envs.trainers.resume import run_arguments

    out = shutil.copytree(earlier, tmp_path / "run")
    before = _tree(out)
    trainer = trainers.get_trainer(name)
    monkeypatch.setattr(resume, "resume_point", lambda *a, **k: pytest.fail("read the run"))
    with pytest.raises(ValueError, match=r"continues the run .* overwrite=True would replace"):
        trainer.train(ENV_ID, None, out, steps=256, progress=False, resume=out, overwrite=True)
    with pytest.raises(ValueError, match="pass one of them"):
        run_arguments(trainer, ENV_ID, None, out, seed=0, steps=256, env_kwargs=None, resume=out,
                      overwrite=True)  # fmt: skip
    assert _tree(out) == before


def test_a_run_failing_before_open_leaves_the_folder_unlocked(tmp_path, earlier):
    """An unknown env argument fails as the envs are built, between prepare() and open(): the
    folder (with a .lock a killed run left) is not held by this process."""
    out = shutil.copytree(earlier, tmp_path / "run")
    (out / LOCK_FILE).write_text("4242\n")
    trainer = trainers.get_trainer("sb3-ppo")
    with pytest.raises((TypeError, ValueError, KeyError)):
        trainer.train(ENV_ID, trainer.make_config(ENV_ID, TINY), out, steps=64, progress=False,
                      env_kwargs={"reward__joint_pos_wieght": 1.0}, overwrite=True)  # fmt: skip
    if (out / LOCK_FILE).exists():
        with open(out / LOCK_FILE) as fh:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)  # free: another run can take it
    assert (out / "checkpoints" / "step_128").is_dir() and replaced_runs(out) == []
