"""DAgger executes the teacher with probability beta and learns the teacher's labels (a
constant teacher: an inverted beta or labels taken from the executed actions both passed the
other dagger tests)."""

import numpy as np
import pytest

pytest.importorskip("torch")
from mimic_envs import trainers
from mimic_envs.trainers import dagger as dagger_mod

ENV_ID = "MimicGo2-Custom-v0"
C = 0.5


class _Constant:
    def act(self, obs):
        return np.full(
            (np.asarray(obs).reshape(-1, np.asarray(obs).shape[-1]).shape[0], 12), C, np.float32
        )


def _train(monkeypatch, tmp_path, reference_path, beta_iters, steps):
    monkeypatch.setattr(
        dagger_mod,
        "_load_teacher",
        lambda path: (
            _Constant(),
            {
                "env_id": ENV_ID,
                "obs_mode": "teacher",
                "env_kwargs": {"reference": str(reference_path)},
            },
        ),
    )
    monkeypatch.setattr(dagger_mod, "_check_teacher_outside", lambda *a: None)
    executed = []
    step = dagger_mod._SerialEnvs.step
    monkeypatch.setattr(
        dagger_mod._SerialEnvs,
        "step",
        lambda self, a: (executed.append(np.array(a)), step(self, a))[1],
    )
    t = trainers.get_trainer("dagger")
    cfg = t.make_config(
        ENV_ID,
        {
            "teacher": str(tmp_path),
            "num_envs": 2,
            "vec_env": "serial",
            "rollout_steps": 64,
            "beta_decay_iterations": beta_iters,
            "bc_epochs": 20,
            "minibatch_size": 64,
            "hidden_sizes": (32,),
            "checkpoint_every": 0,
        },
    )
    run = t.train(ENV_ID, cfg, tmp_path / "run", seed=0, steps=steps, progress=False)
    return run, executed


def test_first_iteration_executes_the_teacher(monkeypatch, tmp_path, reference_path):
    _, executed = _train(monkeypatch, tmp_path, reference_path, beta_iters=4, steps=128)
    np.testing.assert_allclose(
        np.concatenate(executed), C
    )  # beta = 1: every action is the teacher's


def test_student_learns_the_teacher_labels_on_its_own_states(monkeypatch, tmp_path, reference_path):
    run, _ = _train(monkeypatch, tmp_path, reference_path, beta_iters=0, steps=512)  # beta = 0
    import gymnasium as gym

    policy = trainers.load_policy(run.policy_dir)
    env = gym.make(ENV_ID, reference=reference_path, obs_mode="student")
    obs, _ = env.reset(seed=3)
    assert np.abs(policy.act(obs) - C).max() < 0.15
