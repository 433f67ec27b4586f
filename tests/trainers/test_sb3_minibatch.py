"""A minibatch never exceeds one rollout (num_envs * num_steps): sb3-ppo and torchrl-ppo cut it
to the rollout with one warning, the Eureka candidate trainer silently."""

from __future__ import annotations

import json
import warnings

import pytest

from mimic_envs.trainers.ppo_config import fit_minibatch
from mimic_envs.trainers.sb3_ppo import SB3PPOConfig
from reference_gen.eureka.ppo_trainer import _minibatch_within_rollout


def test_a_minibatch_over_the_rollout_is_cut_to_it_with_one_warning():
    with pytest.warns(UserWarning, match=r"minibatch_size 512 .* using 128") as caught:
        cfg = fit_minibatch(SB3PPOConfig(num_envs=4))  # 4 x 32 = 128 < 512
    assert cfg.minibatch_size == 128 and len(caught) == 1


def test_a_run_under_one_rollout_is_left_to_rollout_sizes():
    """100 steps at num_envs=4 is one short rollout of 25 steps per robot: rollout_sizes gives
    it its minibatch (100), so the cut to 128 and its note would both be wrong."""
    cfg = SB3PPOConfig(num_envs=4)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert fit_minibatch(cfg, steps=100) is cfg


def test_a_minibatch_within_the_rollout_is_kept():
    cfg = SB3PPOConfig(num_envs=10, num_steps=128)  # 1280 > 512: as configured
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert fit_minibatch(cfg) is cfg
        assert fit_minibatch(SB3PPOConfig()).minibatch_size == 512  # defaults: 64 x 32 = 2048


def test_torchrl_config_is_cut_as_well():
    pytest.importorskip("torchrl")
    from mimic_envs.trainers.torchrl_ppo import TorchRLPPOConfig

    with pytest.warns(UserWarning, match="using 256"):
        cfg = fit_minibatch(TorchRLPPOConfig(num_envs=4))  # 4 x 64 = 256 < 1024: else no update
    assert cfg.minibatch_size == 256


def test_eureka_cuts_the_default_minibatch_silently_and_keeps_an_explicit_one():
    cfg = SB3PPOConfig(num_envs=4)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert _minibatch_within_rollout(cfg, {}).minibatch_size == 128
        assert _minibatch_within_rollout(cfg, {"minibatch_size": 512}).minibatch_size == 512


def test_the_help_example_trains_without_sb3_warning(tmp_path):
    pytest.importorskip("stable_baselines3")
    from mimic_cli.main import main

    out = tmp_path / "x"
    argv = ["train", "MimicGo2-Trot-v0", "--steps", "256", "--set", "num_envs=4"]
    with warnings.catch_warnings(), pytest.warns(UserWarning, match="using 128"):
        warnings.filterwarnings("error", message=".*mini-batch size.*")
        assert main([*argv, "--out", str(out), "--no-progress"]) == 0
    assert json.loads((out / "config.json").read_text())["config"]["minibatch_size"] == 128
