"""`mimic train --overwrite` keeps the earlier run until the new one has a checkpoint (an error
in the first update, a plug-in that fails), and SIGTERM stops a run as Ctrl-C does."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mimic_cli.commands.train import sigterm_as_interrupt
from mimic_cli.main import main
from mimic_envs import trainers
from mimic_envs.trainers.base import Trainer, replaced_runs

pytest.importorskip("stable_baselines3")
ENV_ID = "MimicGo2-Trot-v0"
SETS = ("num_envs=4", "num_steps=16", "minibatch_size=32", "update_epochs=1",
        "hidden_sizes=[16]", "checkpoint_every=0")  # fmt: skip
TINY = ["--no-progress", "--no-randomize", *(a for s in SETS for a in ("--set", s))]


def _tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def test_an_error_in_the_first_update_keeps_the_earlier_run(tmp_path, capsys, monkeypatch):
    import torch

    out = tmp_path / "run"
    assert main(["train", ENV_ID, "--out", str(out), "--steps", "64", *TINY]) == 0
    before = _tree(out)

    def diverged(self, *args, **kwargs):  # as --set learning_rate=1e6 ... can end
        raise ValueError("Expected parameter scale ... but found invalid values")

    monkeypatch.setattr(torch.optim.Adam, "step", diverged)
    argv = ["train", ENV_ID, "--out", str(out), "--steps", "2048", "--overwrite", *TINY]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "moved the earlier run" in err and "the earlier run there is back" in err
    assert _tree(out) == before


class FailingPlugin(Trainer):
    """A plug-in written before ``overwrite`` existed, whose run fails."""

    name = "failing"
    config_class = dict

    def make_config(self, env_id, overrides=None):
        return dict(overrides or {})

    def train(self, env_id, config, out_dir, *, seed=0, steps=None, env_kwargs=None, progress=True):
        (Path(out_dir) / "config.json").write_text("{}")
        raise ValueError("the plug-in failed")

    def load_policy(self, policy_dir):
        raise NotImplementedError


def test_a_plugin_without_overwrite_keeps_the_earlier_run_when_it_fails(tmp_path, monkeypatch):
    out = tmp_path / "run"
    assert main(["train", ENV_ID, "--out", str(out), "--steps", "64", *TINY]) == 0
    before = _tree(out)
    monkeypatch.setattr(trainers, "get_trainer", lambda name: FailingPlugin())
    assert main(["train", ENV_ID, "--out", str(out), "--overwrite", "--no-progress"]) == 2
    assert _tree(out) == before and replaced_runs(out) == []


def test_sigterm_is_taken_as_ctrl_c_and_the_handler_restored():
    previous = signal.getsignal(signal.SIGTERM)
    with pytest.raises(KeyboardInterrupt), sigterm_as_interrupt():
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)  # the handler raises at once
    assert signal.getsignal(signal.SIGTERM) is previous


@pytest.mark.slow
def test_sigterm_to_mimic_train_saves_the_policy(tmp_path):
    """A real SIGTERM (a time-out, docker stop) to `mimic train`: the last update is saved."""
    out = tmp_path / "run"
    argv = [sys.executable, "-m", "mimic_cli.main", "train", ENV_ID, "--out", str(out),
            "--steps", "400000", *TINY]  # fmt: skip
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "MUJOCO_GL": "egl"})  # fmt: skip
    deadline = time.monotonic() + 60
    while not (out / "tb" / "progress.csv").is_file() and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(1.0)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    record = json.loads((out / "config.json").read_text())
    n = record["trained_steps"]
    assert record["interrupted"] is True and n > 0
    assert err.strip().splitlines()[-1] == (
        f"interrupted after {n} env steps trained; policy saved to {out / 'policy'}"
    )
    assert trainers.load_policy(out).obs_mode == "teacher"
    assert not (out / ".lock").exists()


def test_a_folder_another_process_trains_in_is_refused(tmp_path, capsys):
    import fcntl

    out = tmp_path / "run"
    assert main(["train", ENV_ID, "--out", str(out), "--steps", "64", *TINY]) == 0
    before = _tree(out)
    capsys.readouterr()
    with open(out / ".lock", "w") as fh:  # a live `mimic train --resume` in that folder
        fh.write("4242\n")
        fh.flush()
        fcntl.flock(fh, fcntl.LOCK_EX)
        assert main(["train", ENV_ID, "--resume", str(out), "--steps", "128"]) == 2
        assert main(["train", ENV_ID, "--out", str(out), "--steps", "64", "--overwrite",
                     *TINY]) == 2  # fmt: skip
    err = capsys.readouterr().err.splitlines()
    assert err == [f"error: run folder {out} is in use by another run (pid 4242); wait for it "
                   "to end or choose another --out"] * 2  # fmt: skip
    assert {k: v for k, v in _tree(out).items() if k != ".lock"} == before


def test_eval_refuses_an_existing_video_without_overwrite(tmp_path, capsys):
    from mimic_cli.main import main as mimic_main

    video = tmp_path / "mine.gif"
    video.write_bytes(b"my precious video")
    argv = ["eval", "MimicGo2-Trot-v0", "--policy", str(tmp_path / "nowhere"), "--video"]
    assert mimic_main([*argv, str(video)]) == 2
    assert "exists; pass --overwrite to replace it" in capsys.readouterr().err
    assert video.read_bytes() == b"my precious video"


class InterruptedPlugin(FailingPlugin):
    """A plug-in without ``overwrite`` that saved checkpoints and its policy, then got Ctrl-C."""

    name = "interrupted"

    def train(self, env_id, config, out_dir, *, seed=0, steps=None, env_kwargs=None, progress=True):
        out = Path(out_dir)
        (out / "config.json").write_text(json.dumps({"trainer": "interrupted", "config": {}}))
        for n in (1000, 2000):
            (out / "checkpoints" / f"step_{n}").mkdir(parents=True)
            (out / "checkpoints" / f"step_{n}" / "policy.json").write_text("{}")
        (out / "policy").mkdir()
        (out / "policy" / "policy.json").write_text('{"new": true}')
        raise KeyboardInterrupt


def _fake_run(out: Path) -> Path:
    (out / "checkpoints" / "step_64").mkdir(parents=True)
    (out / "checkpoints" / "step_64" / "policy.json").write_text('{"earlier": true}')
    (out / "config.json").write_text(json.dumps({"trainer": "x", "config": {}}))
    return out


def test_a_plugin_without_overwrite_stopped_after_saving_keeps_both_runs(
    tmp_path, monkeypatch, capsys
):
    out = _fake_run(tmp_path / "run")
    before = _tree(out)
    monkeypatch.setattr(trainers, "get_trainer", lambda name: InterruptedPlugin())
    assert main(["train", ENV_ID, "--out", str(out), "--overwrite", "--no-progress"]) == 130
    (aside,) = replaced_runs(out)
    assert f"the earlier run stays aside in {aside}" in capsys.readouterr().err
    assert {n.removeprefix(aside.name + "/"): b for n, b in _tree(aside).items()} == before
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == ["step_1000", "step_2000"]
    assert (out / "policy" / "policy.json").read_text() == '{"new": true}'


def test_a_plugin_without_overwrite_that_fails_at_once_gets_the_earlier_run_back(
    tmp_path, monkeypatch, capsys
):
    out = _fake_run(tmp_path / "run")
    before = _tree(out)
    monkeypatch.setattr(trainers, "get_trainer", lambda name: FailingPlugin())
    assert main(["train", ENV_ID, "--out", str(out), "--overwrite", "--no-progress"]) == 2
    assert "the earlier run there is back" in capsys.readouterr().err
    assert _tree(out) == before and replaced_runs(out) == []


def test_overwrite_of_a_run_whose_checkpoints_link_elsewhere_is_one_line(tmp_path, capsys):
    out = _fake_run(tmp_path / "run")
    (out / "checkpoints").rename(tmp_path / "ckpts")
    (out / "checkpoints").symlink_to(tmp_path / "ckpts")
    assert main(["train", ENV_ID, "--out", str(out), "--overwrite", *TINY]) == 2
    assert capsys.readouterr().err.splitlines() == [
        f"error: {out / 'checkpoints'} is a link to {tmp_path / 'ckpts'}, which holds step_<N> "
        "folders: --overwrite does not replace a run through a link; move them or choose another "
        "--out"
    ]
