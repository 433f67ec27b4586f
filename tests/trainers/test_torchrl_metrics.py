"""torchrl's batched env reports the finished step's reward terms and errors on done steps."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("torchrl")

import torch

from mimic_envs.envs.rewards import TERM_NAMES
from mimic_envs.trainers.torchrl_env import make_batched_env


def test_done_steps_carry_the_finished_steps_metrics():
    """torchrl swaps each info key's final_info value in on done rows: without the metrics
    there, every term and error read 0 at every episode's end."""
    env = make_batched_env("MimicGo2-Trot-v0", {}, 4, num_threads=1)
    torch.manual_seed(0)
    rollout = env.rollout(90, break_when_any_done=False)
    nxt = rollout["next"]
    done = nxt["done"][..., 0]
    metrics, reward = nxt["mimic_metrics"], nxt["reward"][..., 0]
    assert int(done.sum()) > 0
    terms = metrics[..., : len(TERM_NAMES)].sum(-1)
    np.testing.assert_allclose(terms[done].numpy(), reward[done].numpy(), atol=1e-4)
    assert (metrics[done] != 0).any(dim=-1).all()
    env.close()
