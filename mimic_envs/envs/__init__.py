"""Gymnasium imitation envs: `MimicEnv`, its config, and the registration of env ids.

>>> import gymnasium as gym
>>> import mimic_envs  # registers Mimic{Robot}-{Skill}-v0 for every registered reference
>>> env = gym.make("MimicGo2-Custom-v0", reference="my_trot.npz")  # doctest: +SKIP
>>> envs = gym.make_vec("MimicGo2-Trot-v0", num_envs=64)  # N robots, one process  # doctest: +SKIP
"""

from mimic_envs.envs.config import MimicEnvConfig, make_config
from mimic_envs.envs.imitation_env import MimicEnv
from mimic_envs.envs.registration import register_envs, registered_ids
from mimic_envs.envs.vector_env import MimicVecEnv

__all__ = [
    "MimicEnv",
    "MimicEnvConfig",
    "MimicVecEnv",
    "make_config",
    "register_envs",
    "registered_ids",
]
