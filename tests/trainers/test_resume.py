"""``train(..., resume=RUN)`` continues an sb3-ppo or torchrl-ppo run from its latest
checkpoint in its own folder: weights, critic, Adam state, normalizers, step size and step
count carry over; the envs restart their episodes (their physics state is not saved), so the
rollouts after the resume point are other samples than an uninterrupted run's."""

from __future__ import annotations

import json
import shutil
import warnings
import zipfile
from pathlib import Path

import pytest

pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

import torch

from mimic_envs import trainers
from mimic_envs.envs.reference_record import reference_record
from mimic_envs.trainers.resume import TRAIN_STATE_FILE, read_train_state, resume_point
from mimic_envs.trainers.run_folder import TrainingInterrupted, resume_seed

ENV_ID = "MimicGo2-Trot-v0"
K = 128  # two updates of 4 robots x 16 steps
COMMON = {"num_envs": 4, "num_steps": 16, "minibatch_size": 32, "update_epochs": 1,
          "hidden_sizes": [16], "checkpoint_every": 64, "lr_schedule": "constant",
          "target_kl": None}  # fmt: skip
# constant: a linear schedule anneals over the steps each run was asked for (K, then 2K)
CONFIGS = {"sb3-ppo": COMMON, "torchrl-ppo": {**COMMON, "obs_norm_steps": 64}}
ADAM_STEPS_PER_UPDATE = 2  # 64 rows in minibatches of 32, one epoch


def _train(name: str, out: Path, steps: int, resume: bool = False) -> trainers.TrainResult:
    trainer = trainers.get_trainer(name)
    if resume:
        return trainer.train(ENV_ID, None, out, steps=steps, progress=False, resume=out)
    config = trainer.make_config(ENV_ID, CONFIGS[name])
    return trainer.train(ENV_ID, config, out, steps=steps, env_kwargs={"randomize": False},
                         progress=False)  # fmt: skip


def _actor(name: str, folder: Path) -> dict[str, torch.Tensor]:
    """The actor's (sb3: the whole policy's) weights saved in a policy folder."""
    if name == "torchrl-ppo":
        return torch.load(folder / "actor.pt", weights_only=True)["state_dict"]
    with zipfile.ZipFile(folder / "model.zip") as archive, archive.open("policy.pth") as fh:
        return torch.load(fh, weights_only=True)


def _optimizer(name: str, folder: Path) -> dict:
    if name == "torchrl-ppo":
        return read_train_state(folder)["optimizer"]
    with (
        zipfile.ZipFile(folder / "model.zip") as archive,
        archive.open("policy.optimizer.pth") as fh,
    ):
        return torch.load(fh, weights_only=True)


def _adam_steps(name: str, folder: Path) -> int:
    """Adam's step count (the same for every parameter)."""
    steps = {int(s["step"]) for s in _optimizer(name, folder)["state"].values()}
    assert len(steps) == 1
    return steps.pop()


def _equal(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


@pytest.fixture(scope="module", params=["sb3-ppo", "torchrl-ppo"])
def runs(request, tmp_path_factory) -> tuple[str, Path, Path, Path]:
    """(trainer, K run, K run resumed to 2K, uninterrupted 2K run), same seed."""
    name, base = request.param, tmp_path_factory.mktemp(request.param)
    _train(name, base / "short", K)
    shutil.copytree(base / "short", base / "resumed")
    _train(name, base / "resumed", 2 * K, resume=True)
    _train(name, base / "long", 2 * K)
    return name, base / "short", base / "resumed", base / "long"


@pytest.mark.slow
def test_a_resumed_run_continues_in_its_folder(runs):
    name, short, resumed, _ = runs
    record = json.loads((resumed / "config.json").read_text())
    assert (record["trained_steps"], record["steps"], record["resumed_from"]) == (2 * K, 2 * K, K)
    assert record["seed"] == 0 and record["env_kwargs"]["randomize"] is False
    earlier = json.loads((short / "config.json").read_text())["seconds"]
    assert record["seconds_total"] == pytest.approx(earlier + record["seconds"])
    names = sorted(p.name for p in (resumed / "checkpoints").iterdir())
    assert names == ["step_128", "step_192", "step_256", "step_64"]
    for step in ("step_64", "step_128"):  # the checkpoints it resumed from stay as they were
        assert _equal(_actor(name, short / "checkpoints" / step),
                      _actor(name, resumed / "checkpoints" / step))  # fmt: skip
    steps = [float(row.split(",")[_column(resumed, "time/total_timesteps")])
             for row in (resumed / "tb/progress.csv").read_text().splitlines()[1:]]  # fmt: skip
    assert steps == [64, 128, 192, 256]  # progress.csv goes on at the resume point
    assert trainers.load_policy(resumed).act  # the policy loads as before
    assert (resumed / "policy" / TRAIN_STATE_FILE).is_file()


def _column(run: Path, name: str) -> int:
    return (run / "tb/progress.csv").read_text().splitlines()[0].split(",").index(name)


@pytest.mark.slow
def test_resume_carries_the_training_state_over(runs):
    """Up to K both runs are the same run; after it the resumed one has trained the same
    number of updates (Adam's step count), with its normalizers counted on, but on other
    rollouts (the envs restarted), so its weights differ."""
    name, short, resumed, long = runs
    assert _equal(_actor(name, short / "policy"), _actor(name, long / "checkpoints/step_128"))
    assert _adam_steps(name, short / "policy") == 2 * ADAM_STEPS_PER_UPDATE
    assert _adam_steps(name, resumed / "policy") == _adam_steps(name, long / "policy")
    assert _adam_steps(name, resumed / "policy") == 4 * ADAM_STEPS_PER_UPDATE
    assert not _equal(_actor(name, resumed / "policy"), _actor(name, long / "policy"))
    before, after = read_train_state(short / "policy"), read_train_state(resumed / "policy")
    uninterrupted = read_train_state(long / "policy")
    if name == "sb3-ppo":
        # VecNormalize counts every observation, the resumed run's extra reset among them
        assert after["obs_rms"]["count"] == before["obs_rms"]["count"] + K + 4
        assert after["obs_rms"]["count"] == uninterrupted["obs_rms"]["count"] + 4
        assert after["ret_rms"]["count"] == uninterrupted["ret_rms"]["count"]
        assert after["n_updates"] == uninterrupted["n_updates"] == 4
    else:
        assert after["return_scaler"]["count"] == uninterrupted["return_scaler"]["count"] == 2 * K
        assert after["lr"] == uninterrupted["lr"]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["sb3-ppo", "torchrl-ppo"])
def test_resuming_the_same_checkpoint_twice_trains_alike(tmp_path, name):
    _train(name, tmp_path / "a", K)
    shutil.copytree(tmp_path / "a", tmp_path / "b")
    _train(name, tmp_path / "a", 2 * K, resume=True)
    _train(name, tmp_path / "b", 2 * K, resume=True)
    assert _equal(_actor(name, tmp_path / "a/policy"), _actor(name, tmp_path / "b/policy"))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["sb3-ppo", "torchrl-ppo"])
def test_ctrl_c_in_a_resumed_run(tmp_path, monkeypatch, name):
    run = tmp_path / "run"
    _train(name, run, K)
    before = (run / "config.json").read_text()
    calls = [0]
    step = torch.optim.Adam.step

    def interrupting(self, *args, **kwargs):
        calls[0] += 1
        if calls[0] in stop_at:
            raise KeyboardInterrupt
        return step(self, *args, **kwargs)

    monkeypatch.setattr(torch.optim.Adam, "step", interrupting)
    stop_at = {1}  # in the first update: nothing new to save, the run is left as it was
    with pytest.raises(TrainingInterrupted, match="is as it was") as info:
        _train(name, run, 2 * K, resume=True)
    assert info.value.env_steps == K
    assert (run / "config.json").read_text() == before
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == ["step_128", "step_64"]
    calls[0], stop_at = 0, {ADAM_STEPS_PER_UPDATE + 1}  # in the second update: the first saved
    with pytest.raises(TrainingInterrupted, match=f"after {K + 64} env steps"):
        _train(name, run, 2 * K, resume=True)
    record = json.loads((run / "config.json").read_text())
    assert (record["trained_steps"], record["interrupted"], record["resumed_from"]) == (
        K + 64,
        True,
        K,
    )
    assert _adam_steps(name, run / "checkpoints/step_192") == 3 * ADAM_STEPS_PER_UPDATE
    stop_at = set()
    assert _train(name, run, 2 * K, resume=True).env_steps == 2 * K  # then on from there
    assert json.loads((run / "config.json").read_text())["resumed_from"] == K + 64


def _fake_run(folder: Path, trainer: str = "sb3-ppo", **record) -> Path:
    folder.mkdir(parents=True)
    payload = {"trainer": trainer, "env_id": ENV_ID, "seed": 0, "steps": 64, "config": {},
               **record}  # fmt: skip
    (folder / "config.json").write_text(json.dumps(payload))
    return folder


def test_resume_refuses_what_it_cannot_continue(tmp_path):
    with pytest.raises(FileNotFoundError, match="is not a training run"):
        resume_point(tmp_path, "sb3-ppo", ENV_ID, 128)
    run = _fake_run(tmp_path / "run")
    with pytest.raises(ValueError, match="is a sb3-ppo run, not a torchrl-ppo one"):
        resume_point(run, "torchrl-ppo", ENV_ID, 128)
    with pytest.raises(ValueError, match="trained on MimicGo2-Trot-v0, not MimicGo2-Bound-v0"):
        resume_point(run, "sb3-ppo", "MimicGo2-Bound-v0", 128)
    with pytest.raises(FileNotFoundError, match="no checkpoint to resume from"):
        resume_point(run, "sb3-ppo", ENV_ID, 128)
    with pytest.raises(ValueError, match="stays in its folder"):
        resume_point(run, "sb3-ppo", ENV_ID, 128, out_dir=tmp_path / "elsewhere")
    checkpoint = run / "checkpoints" / "step_64"
    checkpoint.mkdir(parents=True)
    (checkpoint / "policy.json").write_text(
        json.dumps({"trainer": "sb3-ppo", "obs_mode": "teacher", "env_steps": 64})
    )
    with pytest.raises(ValueError, match=r"no train_state.pt \(written before runs could resume\)"):
        resume_point(run, "sb3-ppo", ENV_ID, 128)  # a checkpoint of an older version
    (checkpoint / TRAIN_STATE_FILE).write_bytes(b"")
    with pytest.raises(ValueError, match="is not more than the 64 env steps"):
        resume_point(run, "sb3-ppo", ENV_ID, 64)
    with pytest.raises(ValueError, match="trained all its 64 env steps; pass --steps S > 64"):
        resume_point(run, "sb3-ppo", ENV_ID, None)
    point = resume_point(run, "sb3-ppo", ENV_ID, 128)
    assert (point.folder, point.trained_steps, point.total) == (checkpoint, 64, 128)
    trainer = trainers.get_trainer("sb3-ppo")
    assert trainer.resume_config(ENV_ID, point, None) == trainer.make_config(ENV_ID)
    with pytest.raises(ValueError, match=r"trained with another num_envs; .* pass config=None"):
        trainer.resume_config(ENV_ID, point, trainer.make_config(ENV_ID, {"num_envs": 8}))


def test_resume_seed_is_fixed_and_another_stream():
    assert resume_seed(0, 128) == resume_seed(0, 128)
    assert len({resume_seed(0, 128), resume_seed(0, 192), resume_seed(1, 128), 0}) == 4
    assert 0 <= resume_seed(2**40, 10**9) < 2**31


def test_resume_warns_when_the_env_tracks_another_reference(tmp_path):
    run = _fake_run(tmp_path / "run")
    checkpoint = run / "checkpoints" / "step_64"
    checkpoint.mkdir(parents=True)
    (checkpoint / TRAIN_STATE_FILE).write_bytes(b"")
    record = {"robot": "go2", "skill": "Trot", "fingerprint": "0123456789abcdef",
              "file": "/elsewhere/trot.npz"}  # fmt: skip
    info = {"trainer": "sb3-ppo", "obs_mode": "teacher", "env_steps": 64, "reference": record}
    (checkpoint / "policy.json").write_text(json.dumps(info))
    with pytest.warns(
        UserWarning,
        match=r"trained on reference go2 Trot 0123456789abcdef "
        r"\(/elsewhere/trot.npz\); MimicGo2-Trot-v0 now tracks [0-9a-f]{16}",
    ):
        resume_point(run, "sb3-ppo", ENV_ID, 128)
    rebuilt = {**reference_record(ENV_ID), "fingerprint": "0123456789abcdef"}
    info["reference"] = rebuilt  # the same file, since rebuilt
    (checkpoint / "policy.json").write_text(json.dumps(info))
    with pytest.warns(UserWarning, match="that file has changed since .fingerprint now"):
        resume_point(run, "sb3-ppo", ENV_ID, 128)
    info["reference"] = reference_record(ENV_ID)  # the same motion: no warning
    (checkpoint / "policy.json").write_text(json.dumps(info))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        resume_point(run, "sb3-ppo", ENV_ID, 128)
