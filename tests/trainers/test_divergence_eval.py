"""``evaluate_policy`` and ``mimic eval`` flag a policy that outputs NaN actions (a diverged
run's), which the env runs as zero actions and would otherwise score as the zero policy."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("torchrl")

import torch

from mimic_cli.main import main
from mimic_envs import trainers
from mimic_envs.evaluation import ZeroPolicy, action_nan_note, evaluate_policy

ENV_ID = "MimicGo2-Trot-v0"


class NaNPolicy:
    """Acts NaN on every step (``every`` > 1: on every ``every``-th step, else zeros)."""

    obs_mode = "teacher"

    def __init__(self, act_dim: int = 12, every: int = 1) -> None:
        self.act_dim, self.every, self.steps = act_dim, every, 0

    def act(self, obs: np.ndarray) -> np.ndarray:
        self.steps += 1
        value = np.nan if self.steps % self.every == 0 else 0.0
        return np.full(self.act_dim, value, dtype=np.float32)


def test_an_all_nan_policy_is_flagged():
    figures = evaluate_policy(ENV_ID, NaNPolicy(), episodes=1, robustness_episodes=1)
    assert figures["action_nan_fraction"] == 1.0
    assert figures["randomized_action_nan_fraction"] == 1.0
    note = action_nan_note(figures)
    assert "100 % of the nominal steps and 100 % of the randomized steps" in note
    assert "the zero action's, not the policy's" in note


def test_some_nan_actions_and_none():
    figures = evaluate_policy(ENV_ID, NaNPolicy(every=2), episodes=1, robustness_episodes=0)
    assert 0.4 < figures["action_nan_fraction"] < 0.6
    assert "randomized_action_nan_fraction" not in figures
    assert "partly the zero action's" in action_nan_note(figures)
    clean = evaluate_policy(ENV_ID, ZeroPolicy(12), episodes=1, robustness_episodes=0)
    assert clean["action_nan_fraction"] == 0.0 and action_nan_note(clean) == ""
    assert action_nan_note({}) == ""  # an older report without the keys


def test_mimic_eval_warns_of_a_nan_policy(tmp_path, capsys):
    trainer = trainers.get_trainer("torchrl-ppo")
    config = trainer.make_config(ENV_ID, {"num_envs": 2, "num_steps": 32, "minibatch_size": 64,
                                          "hidden_sizes": [16], "obs_norm_steps": 64})  # fmt: skip
    run = trainer.train(ENV_ID, config, tmp_path / "run", steps=64, progress=False)
    actor = run.policy_dir / "actor.pt"
    weights = torch.load(actor, weights_only=True)
    weights["state_dict"] = {k: torch.full_like(v, float("nan"))
                             for k, v in weights["state_dict"].items()}  # fmt: skip
    torch.save(weights, actor)  # what a diverged run saved before runs checked their updates
    argv = ["eval", ENV_ID, "--policy", str(run.out_dir), "--episodes", "1",
            "--robustness-episodes", "0", "--json"]  # fmt: skip
    assert main(argv) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)["action_nan_fraction"] == 1.0  # --json stays parseable
    lines = [line for line in err.splitlines() if "NaN actions" in line]
    assert lines == [
        "warning: the policy output NaN actions in 100 % of the nominal steps: the env ran them "
        "as zero actions, so these figures are the zero action's, not the policy's (diverged "
        "weights? retrain with a lower learning_rate)"
    ]
