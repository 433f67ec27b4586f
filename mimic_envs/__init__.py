"""MimicAgent environments: robots, reference trajectories and Gymnasium envs.

``import mimic_envs`` registers one Gymnasium id per registered reference,
``Mimic{Robot}-{Skill}-v0``; ``gym.make("mimic_envs:MimicGo2W-FrontFlip-v0")`` also works.
"""

__version__ = "0.1.0"

from mimic_envs.envs.registration import register_envs as _register_envs

_register_envs()
