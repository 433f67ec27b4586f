"""A dagger-format policy folder with random weights, for the export and ONNX tests."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import torch

from mimic_envs.trainers.networks import build_mlp
from mimic_envs.trainers.torch_policy import policy_weights, save_torch_policy


def random_student_folder(
    folder: Path, env_id: str, obs_mode: str, env_kwargs: dict[str, Any] | None = None
) -> Path:
    """``folder`` as a dagger run's policy folder for ``env_id`` made with ``env_kwargs``: a
    one-hidden-layer (8) network of seeded random weights for ``obs_mode`` observations."""
    kwargs = {**(env_kwargs or {}), "obs_mode": obs_mode}
    env = gym.make(f"mimic_envs:{env_id}", **kwargs)
    obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]
    env.close()
    torch.manual_seed(0)
    weights = policy_weights(
        build_mlp(obs_dim, (8,), act_dim), head="clip", obs_loc=torch.zeros(obs_dim),
        obs_scale=torch.ones(obs_dim), obs_clip=5.0, hidden_sizes=(8,),
    )  # fmt: skip
    save_torch_policy(folder, "student.pt", weights, trainer="dagger", env_id=env_id,
                      obs_mode=obs_mode, env_kwargs=kwargs)  # fmt: skip
    return folder
