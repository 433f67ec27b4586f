"""A short ``--steps`` budget trains about the steps asked for, in one rollout, with no SB3
warning of a truncated minibatch; long runs keep the configured rollout and minibatch."""

from __future__ import annotations

import logging
import math
import warnings

import pytest

from mimic_envs import trainers
from mimic_envs.trainers.ppo_config import MIN_ROLLOUT_STEPS, rollout_sizes

ENV_ID = "MimicGo2-Custom-v0"

# 6 robots: neither budget below is a multiple, so the old rounding down took two rollouts
# (2000 -> 2 x 333 x 6 = 3996, 100 -> 2 x 16 x 6 = 192) and 1998 left a truncated minibatch
TINY = {
    "num_envs": 6,
    "num_threads": 1,
    "num_steps": 512,  # one default rollout (3072) covers both budgets
    "minibatch_size": 512,
    "update_epochs": 1,
    "hidden_sizes": (32, 32),
    "checkpoint_every": 0,
}


def test_long_runs_keep_the_configured_sizes():
    assert rollout_sizes(2_000_000, 64, 32, 512) == (32, 512)  # sb3-ppo defaults
    assert rollout_sizes(2_000_000, 64, 64, 1024) == (64, 1024)  # torchrl-ppo defaults
    assert rollout_sizes(2048, 64, 32, 512) == (32, 512)  # exactly one rollout
    assert rollout_sizes(3000, 64, 32, 512) == (32, 512)  # two full rollouts


@pytest.mark.parametrize("num_envs", [1, 2, 6, 64])
@pytest.mark.parametrize("minibatch_size", [7, 64, 512])
@pytest.mark.parametrize("total", [1, 5, 100, 999, 1000, 2000, 2047, 2048, 5000])
def test_rollout_covers_a_short_budget_and_the_minibatch_divides_it(
    total, num_envs, minibatch_size
):
    steps, minibatch = rollout_sizes(total, num_envs, 32, minibatch_size)
    rollout = steps * num_envs
    assert MIN_ROLLOUT_STEPS <= steps <= 32
    trained = math.ceil(total / rollout) * rollout  # whole rollouts, as both trainers run
    assert total <= trained < total + rollout
    if total < 32 * num_envs:  # under one default rollout: the one shortest covering it
        assert trained == rollout
        assert steps == max(MIN_ROLLOUT_STEPS, math.ceil(total / num_envs))
    if total >= 32 * num_envs:  # a full rollout: the configured sizes, untouched
        assert (steps, minibatch) == (32, minibatch_size)
    elif rollout <= minibatch_size:
        assert minibatch == rollout
    else:  # never a tiny minibatch: a divisor of at least half the size, or the size itself
        assert minibatch_size / 2 <= minibatch <= minibatch_size
        assert rollout % minibatch == 0 or minibatch == minibatch_size


def test_a_prime_rollout_keeps_a_sensible_minibatch():
    assert rollout_sizes(1994, 1, 2048, 64) == (1994, 64)  # 2 x 997: no divisor near 64
    assert rollout_sizes(2_000_000, 2, 997, 64) == (997, 64)  # a full rollout: as configured
    assert rollout_sizes(2_000_000, 10, 128, 512) == (128, 512)
    assert rollout_sizes(100, 6, 32, 512) == (17, 102)  # one minibatch: the whole rollout


@pytest.mark.slow
@pytest.mark.parametrize("steps", [2000, 100])
def test_sb3_ppo_short_run_trains_the_budget_without_warning(steps, reference_path, tmp_path):
    pytest.importorskip("stable_baselines3")
    trainer = trainers.get_trainer("sb3-ppo")
    config = trainer.make_config(ENV_ID, TINY)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = trainer.train(ENV_ID, config, tmp_path / "run", seed=0, steps=steps,
                               env_kwargs={"reference": str(reference_path)},
                               progress=False)  # fmt: skip
    assert not [w for w in caught if "mini-batch" in str(w.message)], [
        str(w.message) for w in caught
    ]
    one_rollout = TINY["num_envs"] * TINY["num_steps"]
    assert steps <= result.env_steps < steps + one_rollout
    assert result.env_steps == math.ceil(steps / TINY["num_envs"]) * TINY["num_envs"]


@pytest.mark.slow
def test_torchrl_ppo_short_run_trains_the_budget_quietly(reference_path, tmp_path, capfd):
    pytest.importorskip("torchrl")
    trainer = trainers.get_trainer("torchrl-ppo")
    config = trainer.make_config(ENV_ID, {**TINY, "obs_norm_steps": 12})
    result = trainer.train(ENV_ID, config, tmp_path / "run", seed=0, steps=100,
                           env_kwargs={"reference": str(reference_path)},
                           progress=False)  # fmt: skip
    assert result.env_steps == 102  # 17 steps x 6 robots, not a rollout of 512 x 6
    out, err = capfd.readouterr()
    for message in ("does not have specs", "check_env_specs", "LazyTensorStorage"):
        assert message not in out + err, message
    assert not logging.getLogger("torchrl").filters  # the filter is gone after the run
