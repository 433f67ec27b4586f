"""SB3 PPO and a torchrl collector on the batched env; the trainers' run-folder promises."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np

import mimic_envs  # noqa: F401

ENV_ID = "MimicGo2-Custom-v0"


def test_sb3_adapter_puts_the_final_observation_in_infos(reference_path):
    from mimic_envs.trainers.sb3_vec_env import MimicSB3VecEnv

    venv = MimicSB3VecEnv(gym.make_vec(ENV_ID, num_envs=2, reference=str(reference_path)))
    venv.seed(0)
    obs = venv.reset()
    actions = np.zeros((2, 12))
    actions[0] = 1.0  # robot 0 falls; robot 1 stands
    for _ in range(200):
        obs, _, dones, infos = venv.step(actions)
        if dones[0]:
            break
    assert dones[0] and infos[0]["terminal_observation"].shape == obs[0].shape
    assert "TimeLimit.truncated" in infos[0] and "terminal_observation" not in infos[1]
    assert venv.last_info["reward_terms"]["reward_joint_pos"].shape == (2,)
    venv.close()


def test_sb3_ppo_learns_a_few_iterations_on_the_batched_env(reference_path):
    from stable_baselines3 import PPO

    from mimic_envs.trainers.sb3_vec_env import MimicSB3VecEnv

    venv = MimicSB3VecEnv(gym.make_vec(ENV_ID, num_envs=4, reference=str(reference_path)))
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=0)
    model.learn(total_timesteps=3 * 4 * 32)
    assert model.num_timesteps >= 3 * 4 * 32
    venv.close()


def test_a_torchrl_collector_runs_on_the_batched_env(reference_path):
    import torch
    from torchrl.collectors import Collector

    from mimic_envs.trainers.torchrl_env import METRIC_NAMES, make_batched_env

    env = make_batched_env(ENV_ID, {"reference": str(reference_path)}, 4)
    low, high = env.action_spec.space.low, env.action_spec.space.high

    def policy(td):
        return td.set("action", (low + (high - low) * torch.rand(low.shape)).to(torch.float32))

    collector = Collector(env, policy, frames_per_batch=64, total_frames=192)
    batches = list(collector)
    collector.shutdown()
    assert len(batches) == 3 and batches[0].numel() == 64
    assert batches[0]["next", "mimic_metrics"].shape[-1] == len(METRIC_NAMES)


def test_run_folder_records_trained_steps_and_writes_a_checkpoint(reference_path, tmp_path):
    from mimic_envs.trainers import get_trainer

    tr = get_trainer("sb3-ppo")
    cfg = tr.make_config(ENV_ID, {"num_envs": 4, "num_steps": 32, "minibatch_size": 64, "update_epochs": 1,
                                  "checkpoint_every": 0})  # fmt: skip
    run = tr.train(ENV_ID, cfg, tmp_path / "run", steps=256, progress=False,
                   env_kwargs={"reference": str(reference_path)})  # fmt: skip
    config = json.loads((tmp_path / "run" / "config.json").read_text())
    assert config["steps"] == config["config"]["total_steps"] == 256
    assert config["trained_steps"] == run.env_steps >= 256
    assert list((tmp_path / "run" / "checkpoints").glob("step_*/model.zip"))
