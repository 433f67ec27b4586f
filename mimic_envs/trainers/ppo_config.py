"""The PPO hyperparameters shared by ``sb3-ppo`` and ``torchrl-ppo``: one set of names.

``mimic train ENV --set key=value`` takes the same keys whichever PPO trainer runs; each
trainer maps them to its library's own names (CleanRL's names where CleanRL has one):

================  ====================================  ========================================
key               stable-baselines3 ``PPO``             torchrl
================  ====================================  ========================================
num_envs          ``n_envs`` of the vec env             batch size of the env
num_steps         ``n_steps``                           ``frames_per_batch / num_envs``
minibatch_size    ``batch_size``                        replay buffer ``batch_size``
update_epochs     ``n_epochs``                          passes of the update loop
learning_rate     ``learning_rate``                     ``Adam(lr=...)``
lr_schedule       ``lr_schedule`` (set per update)      ``param_groups[...]["lr"]`` per update
desired_kl        (the ``adaptive`` schedule's KL)      (the same)
gamma             ``gamma``                             ``GAE(gamma=...)``
gae_lambda        ``gae_lambda``                        ``GAE(lmbda=...)``
clip_coef         ``clip_range``                        ``ClipPPOLoss(clip_epsilon=...)``
ent_coef          ``ent_coef``                          ``ClipPPOLoss(entropy_coeff=...)``
vf_coef           ``vf_coef``                           ``ClipPPOLoss(critic_coeff=...)``
max_grad_norm     ``max_grad_norm``                     ``clip_grad_norm_`` in the update loop
target_kl         ``target_kl``                         the same early stop (1.5 x target_kl)
init_std          ``log_std_init = log(init_std)``      ``biased_softplus_{init_std}`` scale
hidden_sizes      ``net_arch`` (pi and vf)              ``build_mlp`` of actor and critic
normalize_obs     ``VecNormalize`` (running mean/std)   fixed mean/std of a warm-up rollout
normalize_reward  ``VecNormalize(norm_reward=True)``    :class:`ReturnScaler` on each batch
obs_clip          ``VecNormalize(clip_obs=...)``        clip of the normalized observation
================  ====================================  ========================================

The library names are refused with the new key named (:data:`RENAMED_PPO_KEYS`), so an old
``--set n_envs=16`` fails with one line instead of being ignored or silently mapped.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass, field
from typing import Any, ClassVar, TypeVar

from mimic_envs.trainers.adaptive_lr import check_lr_schedule
from mimic_envs.trainers.config_overrides import check_finite

__all__ = ["MIN_ROLLOUT_STEPS", "RENAMED_PPO_KEYS", "PPOConfig", "rollout_sizes"]

RENAMED_PPO_KEYS: dict[str, str] = {
    "n_envs": "num_envs",
    "n_steps": "num_steps",
    "frames_per_batch": "num_steps (frames_per_batch = num_envs * num_steps)",
    "batch_size": "minibatch_size",
    "n_epochs": "update_epochs",
    "epochs": "update_epochs",
    "clip_range": "clip_coef",
    "clip_epsilon": "clip_coef",
    "entropy_coef": "ent_coef",
    "critic_coef": "vf_coef",
    "log_std_init": "init_std (the standard deviation itself: init_std = exp(log_std_init))",
    "net_arch": "hidden_sizes",
    "n_workers": "num_workers",
}
"""Old library-specific key -> the shared key that replaced it."""


@dataclass(frozen=True)
class PPOConfig:
    """PPO hyperparameters of ``sb3-ppo`` and ``torchrl-ppo`` (defaults sized for a 2-core CPU).

    Each trainer's config class derives from this one and may change a default (said in its
    docstring) or add a field its library needs; the names here mean the same in both.
    """

    renamed_keys: ClassVar[dict[str, str]] = RENAMED_PPO_KEYS

    total_steps: int = 2_000_000
    """Environment steps to train for (``--steps`` overrides)."""
    num_envs: int = 64
    """Robots simulated together (one batched env with ``vec_env="batched"``); each trainer's
    config docstring gives the figures its default was chosen from."""
    vec_env: str = "batched"
    """``"batched"``: every robot in one :class:`~mimic_envs.envs.MimicVecEnv` (``gym.make_vec``,
    physics on every core); ``"serial"``: the old path, one ``gym.make`` env per robot
    stepped in turn in this process (SB3 ``DummyVecEnv``, torchrl ``SerialEnv``);
    ``"subproc"``: one process per robot (SB3 ``SubprocVecEnv``) or ``num_workers``
    processes (torchrl ``ParallelEnv``)."""
    num_threads: int | None = None
    """Physics threads of the batched env (None: every usable core)."""
    obs_mode: str = "teacher"
    """Env observation mode the policy sees."""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments of ``gym.make`` / ``gym.make_vec`` (e.g. ``{"reward": ...}``,
    ``{"reference": "ref.npz"}``); the ``env_kwargs`` argument of ``train()`` wins per key."""
    num_steps: int = 128
    """Rollout length per robot between updates (x num_envs = the PPO batch)."""
    minibatch_size: int = 512
    """Minibatch size of the PPO update."""
    update_epochs: int = 5
    """Passes over each rollout."""
    learning_rate: float = 3e-4
    """Adam step size (the initial one with ``lr_schedule="adaptive"``)."""
    lr_schedule: str = "linear"
    """``"linear"``: ``learning_rate`` annealed to 0 over the run's steps or time budget;
    ``"adaptive"``: after each update the step size follows the measured KL toward
    ``desired_kl``; ``"constant"``: ``learning_rate`` throughout
    (:mod:`~mimic_envs.trainers.adaptive_lr`). Measured with sb3-ppo on
    ``MimicGo2-Trot-v0``, 15-minute runs on a 2-core machine: ``constant`` peaked at 0.95
    imitation reward per step after 3.8M steps, then degraded to 0.80 and its final policy
    fell after 2.3 s; ``linear`` (with ``normalize_reward``) reached 0.97 after 5.1M steps
    and its final policy tracked all five 20 s evaluation episodes; ``adaptive`` at
    ``desired_kl`` 0.01 / 0.02 held the step size at 2e-5 / 6e-5, and after 0.4M steps its
    episodes lasted 131 / 582 steps against the full 1000 of the other two."""
    desired_kl: float = 0.01
    """KL per update that the ``adaptive`` schedule steers to."""
    gamma: float = 0.99
    """Discount factor (50 Hz control: a 2 s horizon)."""
    gae_lambda: float = 0.95
    """GAE lambda."""
    clip_coef: float = 0.2
    """PPO surrogate clipping."""
    ent_coef: float = 0.0
    """Entropy bonus weight."""
    vf_coef: float = 0.5
    """Value-loss weight."""
    max_grad_norm: float = 1.0
    """Gradient clipping."""
    target_kl: float | None = 0.03
    """Stop an update's epochs once the approximate KL exceeds 1.5 x this (None: never)."""
    init_std: float = 0.1
    """Initial standard deviation of the Gaussian policy, in action units: small exploration
    noise as in DeepMimic (the default action scale reaches the whole joint range, so 0.1 is
    already 0.1-0.36 rad; with 0.37 the robot falls within 0.4 s and PPO first learns to end
    episodes)."""
    hidden_sizes: tuple[int, ...] = (256, 256, 128)
    """Hidden layers of actor and critic, ELU (our choice: the paper gives no sizes)."""
    normalize_obs: bool = True
    """Standardize observations (saved with the policy)."""
    obs_clip: float = 10.0
    """Normalized observations are clipped to +-this."""
    normalize_reward: bool = True
    """Divide rewards by a running standard deviation of the discounted return, so the value
    targets stay near unit scale (an imitation reward near 1 per step otherwise gives
    returns near 1 / (1 - gamma) = 100, whose value gradients dominate ``max_grad_norm``)."""
    time_budget_s: float | None = None
    """Stop after this much wall-clock training time, s (None: train for all the steps)."""
    checkpoint_every: int = 200_000
    """Save a checkpoint to ``checkpoints/`` every this many env steps trained on (0: only the
    final); it is named ``step_<N>`` by those steps, so between updates (a rollout apart)."""
    torch_threads: int = 1
    """Torch intra-op threads of the learner (the physics threads use the cores)."""
    device: str = "cpu"
    """Torch device of the learner."""

    def __post_init__(self) -> None:
        check_lr_schedule(self.lr_schedule)
        check_finite(self, type(self).__name__)


MIN_ROLLOUT_STEPS = 2
"""Fewest steps per robot in a rollout of a short run (even one robot's rollout then holds the
two samples that advantage normalization needs; SB3 refuses one)."""


def rollout_sizes(
    total: int, num_envs: int, num_steps: int, minibatch_size: int
) -> tuple[int, int]:
    """``(steps per robot of a rollout, minibatch size)`` for a run of ``total`` env steps.

    A budget of at least one full rollout keeps the configured ``num_steps`` and
    ``minibatch_size`` unchanged. A shorter one gets the shortest rollout that covers it
    (ceil division, at least :data:`MIN_ROLLOUT_STEPS` per robot), so the run trains one
    rollout, not two of a rounded-down one; its minibatch is the whole rollout when that is
    no larger than ``minibatch_size``, else the largest divisor of the rollout between half
    of ``minibatch_size`` and ``minibatch_size`` (no truncated minibatch), else
    ``minibatch_size`` itself (one truncated minibatch per epoch, as the trainers' libraries
    handle it).
    """
    if math.ceil(total / num_envs) >= num_steps:
        return num_steps, minibatch_size
    steps = max(MIN_ROLLOUT_STEPS, math.ceil(total / num_envs))
    rollout = steps * num_envs
    if rollout <= minibatch_size:
        return steps, rollout
    low = max(1, math.ceil(minibatch_size / 2))
    divisor = next((d for d in range(minibatch_size, low - 1, -1) if rollout % d == 0), None)
    return steps, divisor or minibatch_size


_PPO = TypeVar("_PPO", bound=PPOConfig)


def fit_minibatch(config: _PPO, steps: int | None = None) -> _PPO:
    """``config`` with its ``minibatch_size`` cut to one rollout (``num_envs * num_steps``).

    A minibatch larger than the rollout cannot be drawn from it (SB3 warns of a truncated
    minibatch at every update, torchrl's update loop would run none), so it becomes the whole
    rollout, which divides it, and a one-line :class:`UserWarning` says so. A smaller one is
    unchanged, and so is a run of ``steps`` (default ``config.total_steps``) under one
    rollout, whose sizes :func:`rollout_sizes` chooses.
    """
    rollout = config.num_envs * config.num_steps
    total = config.total_steps if steps is None else steps
    if config.minibatch_size <= rollout or math.ceil(total / config.num_envs) < config.num_steps:
        return config
    warnings.warn(
        f"minibatch_size {config.minibatch_size} cannot exceed one rollout (num_envs "
        f"{config.num_envs} x num_steps {config.num_steps} = {rollout}); using {rollout}",
        UserWarning,
        stacklevel=2,
    )
    return dataclasses.replace(config, minibatch_size=rollout)
