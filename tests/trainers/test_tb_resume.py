"""A resumed sb3-ppo run's logs continue the interrupted run's: TensorBoard hides what it
logged past the resume point, and ``progress.csv``'s ``time/iterations`` and
``time/time_elapsed`` count on."""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

import pytest

pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")
pytest.importorskip("tensorboard")

from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from mimic_envs import trainers

ENV_ID = "MimicGo2-Trot-v0"
UPDATE = 64  # env steps per update: 2 robots x 32 steps
CONFIG = {"num_envs": 2, "num_steps": 32, "minibatch_size": 64, "update_epochs": 1,
          "hidden_sizes": [16], "lr_schedule": "constant", "checkpoint_every": UPDATE}  # fmt: skip
TAG = "charts/step_reward"


@pytest.fixture(scope="module")
def resumed(tmp_path_factory) -> Path:
    """A run "killed" after logging 4 updates with its latest checkpoint at 2, resumed to 5."""
    out = tmp_path_factory.mktemp("tb") / "run"
    trainer = trainers.get_trainer("sb3-ppo")
    trainer.train(ENV_ID, trainer.make_config(ENV_ID, CONFIG), out, steps=4 * UPDATE,
                  progress=False)  # fmt: skip
    for n in (3, 4):  # as if killed before these checkpoints were written
        shutil.rmtree(out / "checkpoints" / f"step_{n * UPDATE}")
    shutil.rmtree(out / "policy")
    trainer.train(ENV_ID, None, out, steps=5 * UPDATE, progress=False, resume=out)
    return out


def test_tensorboard_hides_the_points_past_the_resume_point(resumed):
    events = EventAccumulator(str(resumed / "tb"))  # applies the purge, as TensorBoard does
    events.Reload()
    steps = [e.step for e in events.Scalars(TAG)]
    assert len(list((resumed / "tb").glob("events.out.tfevents.*"))) == 2
    assert steps == sorted(set(steps))  # no point twice: the killed run's 3 and 4 are hidden
    assert steps == [n * UPDATE for n in range(1, 6)]


def test_iterations_and_time_count_on(resumed):
    with (resumed / "tb" / "progress.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [float(r["time/total_timesteps"]) for r in rows] == [n * UPDATE for n in range(1, 6)]
    assert [int(r["time/iterations"]) for r in rows] == [1, 2, 3, 4, 5]
    elapsed = [int(r["time/time_elapsed"]) for r in rows]
    assert elapsed == sorted(elapsed)
