"""PPO step-size schedules and reward scaling: what each trainer's update loop relies on."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("torch")

import torch

from mimic_envs.trainers.adaptive_lr import LR_SCHEDULES, StepSizeSchedule
from mimic_envs.trainers.ppo_config import PPOConfig
from mimic_envs.trainers.return_scaler import ReturnScaler


def test_constant_keeps_the_step_size() -> None:
    s = StepSizeSchedule("constant", 3e-4)
    assert [s.next(p, kl) for p, kl in ((0.0, None), (0.5, 1.0), (1.0, 0.0))] == [3e-4] * 3


def test_linear_anneals_to_zero_over_the_run() -> None:
    s = StepSizeSchedule("linear", 3e-4)
    assert s.next(0.0, None) == pytest.approx(3e-4)
    assert s.next(0.25, 0.5) == pytest.approx(2.25e-4)  # the KL plays no part
    assert s.next(1.0, None) == 0.0
    assert s.next(1.5, None) == 0.0


def test_adaptive_follows_the_kl_within_bounds() -> None:
    s = StepSizeSchedule("adaptive", 1e-3, desired_kl=0.01)
    assert s.next(0.0, None) == 1e-3  # no update yet
    assert s.next(0.1, 0.05) == pytest.approx(1e-3 / 1.5)  # KL above 2 x desired: shrink
    assert s.next(0.2, 0.01) == pytest.approx(1e-3 / 1.5)  # within the band: keep
    assert s.next(0.3, 0.001) == pytest.approx(1e-3)  # below half: grow
    assert s.next(0.4, float("nan")) == pytest.approx(1e-3)  # a skipped update changes nothing
    for _ in range(50):
        low = s.next(0.5, 1.0)
    assert low == s.min_lr
    for _ in range(50):
        high = s.next(0.5, 0.0)
    assert high == s.max_lr


def test_an_unknown_schedule_is_refused_when_the_config_is_built() -> None:
    assert set(LR_SCHEDULES) == {"constant", "linear", "adaptive"}
    with pytest.raises(ValueError, match="lr_schedule must be one of constant, linear, adaptive"):
        PPOConfig(lr_schedule="cosine")


def test_return_scaler_divides_by_the_running_std_of_discounted_returns() -> None:
    gamma = 0.9
    scaler = ReturnScaler(gamma)
    rng = np.random.default_rng(0)
    rewards = torch.tensor(rng.uniform(0.5, 1.5, (4, 30)))
    done = torch.zeros(4, 30, dtype=torch.bool)
    done[:, 9] = True  # every robot's episode ends after 10 steps
    returns = np.zeros((4, 30))
    g = np.zeros(4)
    for t in range(30):  # the same returns written out step by step
        g = gamma * g + rewards[:, t].numpy()
        returns[:, t] = g
        g = np.where(done[:, t].numpy(), 0.0, g)
    out = scaler(rewards, done)
    assert scaler.std == pytest.approx(returns.std(), rel=1e-6)
    torch.testing.assert_close(out, rewards / returns.std(), rtol=1e-6, atol=0)


def test_return_scaler_carries_returns_and_statistics_across_batches() -> None:
    scaler, whole = ReturnScaler(0.99), ReturnScaler(0.99)
    rewards = torch.rand(3, 40, dtype=torch.float64)
    done = torch.zeros(3, 40, dtype=torch.bool)
    done[1, 17] = True
    whole(rewards, done)
    scaler(rewards[:, :25], done[:, :25])
    scaler(rewards[:, 25:], done[:, 25:])
    assert scaler.std == pytest.approx(whole.std, rel=1e-9)
