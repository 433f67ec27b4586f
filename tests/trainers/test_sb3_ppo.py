"""The sb3-ppo trainer: a short run writes a loadable policy that `mimic eval` measures."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from mimic_cli.main import main
from mimic_envs.envs.synthetic import trot_reference
from mimic_envs.evaluation import TRACKING_KEYS
from mimic_envs.references import write_npz_atomic
from mimic_envs.trainers import get_trainer, load_policy


@pytest.fixture(scope="module")
def trot_file(tmp_path_factory):
    return write_npz_atomic(trot_reference("go2"), tmp_path_factory.mktemp("ref") / "trot.npz")


@pytest.mark.slow
def test_sb3_ppo_trains_and_eval_reports_every_metric(trot_file, tmp_path, capsys):
    trainer = get_trainer("sb3-ppo")
    cfg = trainer.make_config(
        "MimicGo2-Custom-v0",
        {
            "num_envs": 2,
            "vec_env": "serial",
            "num_steps": 256,
            "minibatch_size": 128,
            "update_epochs": 2,
            "hidden_sizes": [64, 64],
        },
    )
    out = tmp_path / "run"
    result = trainer.train(
        "MimicGo2-Custom-v0",
        cfg,
        out,
        seed=1,
        steps=2048,
        env_kwargs={"reference": str(trot_file)},
        progress=False,
    )
    assert result.env_steps >= 2048
    assert (out / "config.json").is_file() and (out / "policy" / "policy.json").is_file()
    assert list((out / "tb").glob("events.out.tfevents.*")), "no TensorBoard events"
    scalars = (out / "tb" / "progress.csv").read_text().splitlines()[0]
    assert "reward/reward_joint_pos" in scalars and "err/E_JR" in scalars
    with open(out / "tb" / "progress.csv") as f:  # the default linear schedule, per update
        lrs = [float(r["train/learning_rate"]) for r in csv.DictReader(f)
               if r.get("train/learning_rate")]  # fmt: skip
    assert len(lrs) >= 2 and lrs == sorted(lrs, reverse=True)
    assert lrs[0] == pytest.approx(3e-4) and 0 < lrs[-1] < 3e-4  # first update: the full step

    policy = load_policy(out)  # the run folder works as well as run/policy
    assert policy.obs_mode == "teacher"
    import gymnasium as gym

    env = gym.make("MimicGo2-Custom-v0", reference=str(trot_file))
    obs, _ = env.reset(seed=0)
    action = policy.act(obs)
    assert action.shape == (12,) and np.all(np.abs(action) <= 1.0) and np.all(np.isfinite(action))

    code = main(
        [
            "eval",
            "MimicGo2-Custom-v0",
            "--policy",
            str(out / "policy"),
            "--episodes",
            "1",
            "--robustness-episodes",
            "1",
            "--json",
        ]
    )
    assert code == 0
    figures = json.loads(capsys.readouterr().out)
    for key in (
        *TRACKING_KEYS,
        "mean_velocity",
        "velocity_error",
        "periodic_stability",
        "stance_duty",
        "cycle_duration_frames",
        "success_rate",
        "time_to_failure",
        "distance_travelled",
    ):
        assert key in figures, key
    assert all(figures[k] is not None and figures[k] >= 0 for k in TRACKING_KEYS)


def test_unknown_config_key_is_rejected():
    with pytest.raises(
        ValueError, match=r"unknown trainer 'sb3-ppo' config key 'n_env'; valid keys: .*num_envs"
    ):
        get_trainer("sb3-ppo").make_config("MimicGo2-Trot-v0", {"n_env": 3})
