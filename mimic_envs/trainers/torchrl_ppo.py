"""``torchrl-ppo``: PPO on a Mimic env built from torchrl's own components.

The same algorithm as ``sb3-ppo`` (the paper's privileged teacher) written with torchrl:
``GymWrapper`` around ``gym.make``, a ``TransformedEnv`` with a fixed ``ObservationNorm``
fitted on a warm-up rollout, a ``SerialEnv`` of envs (or ``ParallelEnv`` workers, each
stepping a ``SerialEnv``), a ``Collector``, a ``ProbabilisticActor`` with a ``TanhNormal``
head, a ``ValueOperator``, ``GAE``, ``ClipPPOLoss`` and a replay buffer with
``SamplerWithoutReplacement`` for the minibatches. :meth:`TorchRLPPOTrainer.train` reads
top to bottom like a CleanRL script.

Scaling past one machine: the only line to change is the ``Collector(...)`` call in the
"collector" section of :meth:`TorchRLPPOTrainer.train`. Pass ``backend="ray"`` (a
``torchrl.collectors.distributed.RayCollector``), ``backend="rpc"`` (``RPCCollector``) or
``backend="distributed"`` (``DistributedCollector``, torch.distributed over TCP/NCCL, with
``launcher="submitit"`` for SLURM) together with ``num_collectors=N`` and ``sync=True``, or
construct one of those classes from ``torchrl.collectors.distributed`` directly; each remote
worker then builds its own env with ``make_env_fn`` (a picklable ``functools.partial``, and
the ``ObservationNorm`` is fixed, so every worker normalizes alike). The training loop
already calls ``collector.update_policy_weights_()`` after every update, which is how those
collectors ship the new actor weights to their workers; nothing else in the loop changes.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from mimic_envs.envs.rewards import TERM_NAMES, TRACKING_ERRORS
from mimic_envs.trainers.base import (
    Trainer,
    TrainResult,
    read_policy_info,
    write_policy_info,
    write_run_config,
)
from mimic_envs.trainers.networks import build_mlp
from mimic_envs.trainers.rollout_stats import make_progress, progress_postfix

WEIGHTS_FILE = "actor.pt"
METRIC_NAMES: tuple[str, ...] = tuple(f"reward/{n}" for n in TERM_NAMES) + tuple(
    f"err/{n}" for n in TRACKING_ERRORS
)
"""TensorBoard names of the entries of ``info["mimic_metrics"]``, in order."""
_LOSS_NAMES = {
    "loss_objective": "policy",
    "loss_critic": "value",
    "loss_entropy": "entropy_loss",
    "entropy": "entropy",
    "kl_approx": "approx_kl",
    "clip_fraction": "clip_fraction",
    "explained_variance": "explained_variance",
}
"""ClipPPOLoss outputs logged as ``losses/<name>`` (CleanRL's names where it has one)."""


@dataclass(frozen=True)
class TorchRLPPOConfig:
    """Hyperparameters of the ``torchrl-ppo`` trainer (defaults tuned for a 2-core CPU)."""

    total_steps: int = 2_000_000
    """Environment steps to train for (``--steps`` overrides)."""
    n_envs: int = 16
    """Environments in all, stepped as one batch through the policy (a torchrl ``SerialEnv``
    per worker): torchrl's per-step overhead is paid once per batch, not once per env."""
    vec_env: str = "batched"
    """``"batched"``: torchrl's ``GymWrapper`` around ``gym.make_vec`` (all robots in one
    :class:`~mimic_envs.envs.MimicVecEnv`, physics on every core); ``"serial"``: the old path,
    a ``SerialEnv`` of ``gym.make`` envs (a ``ParallelEnv`` of them with ``n_workers`` > 1)."""
    num_threads: int | None = None
    """Physics threads of the batched env (None: every usable core)."""
    n_workers: int = 1
    """``"serial"`` only: env worker processes (a ``ParallelEnv`` of SerialEnvs when > 1).
    1 on a 2-core machine: measured, in-process collection beat 2 workers by ~1.5x, as the
    ParallelEnv's main process competes with its workers for the cores."""
    obs_mode: str = "teacher"
    """Env observation mode the policy sees."""
    frames_per_batch: int = 4096
    """Env steps collected between updates (rounded down to a multiple of the env count)."""
    minibatch_size: int = 1024
    """Minibatch size of the PPO update."""
    epochs: int = 5
    """Passes over each batch (advantages are recomputed before each pass)."""
    learning_rate: float = 3e-4
    """Adam step size."""
    gamma: float = 0.99
    """Discount factor (50 Hz control: a 2 s horizon)."""
    gae_lambda: float = 0.95
    """GAE lambda."""
    clip_epsilon: float = 0.2
    """PPO surrogate clipping."""
    entropy_coef: float = 0.0
    """Entropy bonus weight (0: no bonus; TanhNormal's entropy is a Monte-Carlo estimate)."""
    critic_coef: float = 0.5
    """Value-loss weight."""
    max_grad_norm: float = 1.0
    """Gradient clipping."""
    init_std: float = 0.1
    """Initial pre-tanh standard deviation of the policy: small exploration noise as in
    DeepMimic and sb3-ppo's default (the default action scale reaches the whole joint range)."""
    hidden_sizes: tuple[int, ...] = (256, 256, 128)
    """Hidden layers of actor and critic, ELU (our choice: the paper gives no sizes)."""
    normalize_obs: bool = True
    """Standardize observations with a fixed ``ObservationNorm`` (saved with the policy)."""
    obs_norm_steps: int = 2000
    """Warm-up env steps whose observations fit the normalizer (actions tanh(N(0, init_std)))."""
    obs_clip: float = 10.0
    """Normalized observations are clipped to +-this."""
    checkpoint_every: int = 200_000
    """Save a checkpoint every this many env steps (0: only the final policy)."""
    torch_threads: int = 1
    """Torch intra-op threads of the trainer process (2 measured no faster on 2 cores)."""
    device: str = "cpu"
    """Torch device of the learner (and of the env with ``backend="warp"``)."""
    backend: str = "mujoco"
    """Physics of the batched env: ``"mujoco"`` (CPU) or ``"warp"`` (MuJoCo Warp on ``device``:
    observations, collector, GAE, loss and optimizer all on that device; ``gpu`` extra)."""


class MimicMetricsInfo(gym.Wrapper):
    """Adds ``info["mimic_metrics"]``: reward terms then tracking errors as one float32 vector.

    torchrl keeps only fixed-shape info entries (read by an info-dict reader), so the two
    nested dicts of :class:`~mimic_envs.envs.MimicEnv` are flattened in :data:`METRIC_NAMES`
    order. Reset has no terms: NaN, which the statistics skip.
    """

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        info["mimic_metrics"] = np.full(len(METRIC_NAMES), np.nan, dtype=np.float32)
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        terms, errors = info["reward_terms"], info["tracking_errors"]
        values = [terms[n] for n in TERM_NAMES] + [errors[n] for n in TRACKING_ERRORS]
        info["mimic_metrics"] = np.asarray(values, dtype=np.float32)
        return obs, reward, terminated, truncated, info


def make_env_fn(env_id: str, env_kwargs: dict[str, Any], n: int = 1) -> Any:
    """One torchrl env (``n == 1``) or a ``SerialEnv`` of ``n``; picklable as a partial."""
    from torchrl.data import Unbounded
    from torchrl.envs import GymWrapper, SerialEnv
    from torchrl.envs.gym_like import default_info_dict_reader

    if n > 1:
        return SerialEnv(n, functools.partial(make_env_fn, env_id, env_kwargs, 1))
    make_id = env_id if ":" in env_id else f"mimic_envs:{env_id}"
    # gym.make + GymWrapper (not GymEnv(id, **kwargs)): GymEnv reads some keyword names
    # itself, while the env's overrides must all reach MimicEnv.
    env = GymWrapper(MimicMetricsInfo(gym.make(make_id, **env_kwargs)))
    spec = {"mimic_metrics": Unbounded(shape=(len(METRIC_NAMES),), dtype=torch.float32)}
    env.set_info_dict_reader(default_info_dict_reader(["mimic_metrics"], spec=spec))
    return env


class VecMetricsInfo(gym.vector.VectorWrapper):
    """:class:`MimicMetricsInfo` for a vector env: ``info["mimic_metrics"]`` of shape (N, M)."""

    @property
    def autoreset_mode(self) -> Any:
        return self.env.autoreset_mode

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, _ = self.env.reset(**kwargs)
        return obs, {
            "mimic_metrics": np.full((self.num_envs, len(METRIC_NAMES)), np.nan, np.float32)
        }

    def step(self, actions: Any) -> tuple[Any, Any, Any, Any, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(actions)
        terms, errors = info["reward_terms"], info["tracking_errors"]
        cols = [terms[n] for n in TERM_NAMES] + [errors[n] for n in TRACKING_ERRORS]
        # torchrl reads fixed-shape entries only (and the final observations of SAME_STEP
        # autoreset): the nested dicts and the object array of reasons stay out
        out = {"mimic_metrics": np.stack(cols, axis=1).astype(np.float32)}
        if "final_obs" in info:
            out["final_obs"], out["_final_obs"] = info["final_obs"], info["_final_obs"]
        return obs, reward, terminated, truncated, out


def make_batched_env(
    env_id: str,
    env_kwargs: dict[str, Any],
    n: int,
    num_threads: int | None = None,
    backend: str = "mujoco",
    device: str = "cpu",
) -> Any:
    """torchrl's ``GymWrapper`` around ``gym.make_vec(env_id, num_envs=n)`` (one process);
    with ``backend="warp"`` the env lives on ``device``."""
    from torchrl.data import Unbounded
    from torchrl.envs import GymWrapper
    from torchrl.envs.gym_like import default_info_dict_reader

    make_id = env_id if ":" in env_id else f"mimic_envs:{env_id}"
    where = {"num_threads": num_threads} if backend == "mujoco" else {"device": device}
    venv = gym.make_vec(make_id, num_envs=n, vectorization_mode="vector_entry_point",
                        backend=backend, **where, **env_kwargs)  # fmt: skip
    on_device = {"device": device} if backend == "warp" else {}
    env = GymWrapper(VecMetricsInfo(venv), **on_device)
    spec = {"mimic_metrics": Unbounded(shape=(n, len(METRIC_NAMES)), dtype=torch.float32)}
    env.set_info_dict_reader(default_info_dict_reader(["mimic_metrics"], spec=spec))
    return env


class TorchRLPolicy:
    """A trained ``torchrl-ppo`` actor as a plain torch MLP (torchrl is not needed to act).

    ``act`` returns the deterministic action ``low + (high - low) (tanh(loc) + 1) / 2``: the
    pre-tanh Gaussian's mean pushed through the TanhNormal's squashing.
    """

    def __init__(self, policy_dir: Path, info: dict[str, Any]) -> None:
        self.env_id: str = info["env_id"]
        self.obs_mode: str = info["obs_mode"]
        w = torch.load(policy_dir / WEIGHTS_FILE, map_location="cpu", weights_only=True)
        self.act_dim = int(w["act_dim"])
        self.net = build_mlp(int(w["obs_dim"]), tuple(w["hidden_sizes"]), 2 * self.act_dim)
        self.net.load_state_dict(w["state_dict"])
        self.net.eval()
        self._loc, self._scale, self._clip = w["obs_loc"], w["obs_scale"], float(w["obs_clip"])
        self._low, self._high = w["action_low"], w["action_high"]

    @torch.no_grad()
    def act(self, obs: Any) -> np.ndarray:
        """Action for one observation ``(obs_dim,)`` or a batch ``(B, obs_dim)``."""
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32))
        x = ((x - self._loc) / self._scale).clamp(-self._clip, self._clip)
        loc = self.net(x)[..., : self.act_dim]  # NormalParamExtractor: loc first, scale second
        action = self._low + (self._high - self._low) * (torch.tanh(loc) + 1.0) / 2.0
        return action.numpy()


class TorchRLPPOTrainer(Trainer):
    """torchrl PPO (``mimic train ENV --trainer torchrl-ppo``); see the module docstring."""

    name = "torchrl-ppo"
    config_class = TorchRLPPOConfig

    def train(
        self,
        env_id: str,
        config: TorchRLPPOConfig,
        out_dir: Path,
        *,
        seed: int = 0,
        steps: int | None = None,
        env_kwargs: dict[str, Any] | None = None,
        progress: bool = True,
    ) -> TrainResult:
        # torchrl is imported here so that loading a policy (and listing trainers) needs none.
        from tensordict.nn import NormalParamExtractor, TensorDictModule
        from torch.utils.tensorboard import SummaryWriter
        from torchrl.collectors import Collector
        from torchrl.data import LazyTensorStorage, ReplayBuffer
        from torchrl.data.replay_buffers.samplers import SamplerWithoutReplacement
        from torchrl.envs import (
            ClipTransform,
            Compose,
            ObservationNorm,
            ParallelEnv,
            RewardSum,
            StepCounter,
            TransformedEnv,
        )
        from torchrl.modules import ProbabilisticActor, TanhNormal, ValueOperator
        from torchrl.objectives import ClipPPOLoss
        from torchrl.objectives.value import GAE

        # ---- run folder, seeding ----------------------------------------------------------
        if config.vec_env not in ("batched", "serial"):
            raise ValueError(f"vec_env must be 'batched' or 'serial', got {config.vec_env!r}")
        if config.n_envs < 1 or config.n_workers < 1 or config.n_envs % config.n_workers:
            raise ValueError(
                f"n_envs ({config.n_envs}) must be a positive multiple of n_workers "
                f"({config.n_workers}); e.g. --set n_envs=16 --set n_workers=2"
            )
        out_dir = Path(out_dir)
        total = int(steps if steps is not None else config.total_steps)
        config = dataclasses.replace(config, total_steps=total)
        env_kwargs = {"obs_mode": config.obs_mode, **(env_kwargs or {})}
        write_run_config(out_dir, self.name, env_id, seed, total, config, env_kwargs=env_kwargs)
        torch.manual_seed(seed)
        np.random.seed(seed)
        torch.set_num_threads(config.torch_threads)
        # Argument validation of torch.distributions costs more than the MLP at batch 16.
        torch.distributions.Distribution.set_default_validate_args(False)
        device = torch.device(config.device)

        # ---- environments: (ParallelEnv of) SerialEnv, fixed observation normalization ------
        per_worker = config.n_envs // config.n_workers
        env_fn = functools.partial(make_env_fn, env_id, env_kwargs, per_worker)
        if config.backend != "mujoco" and config.vec_env != "batched":
            raise ValueError(f'backend={config.backend!r} needs vec_env="batched"')
        if config.vec_env == "batched":
            base = make_batched_env(env_id, env_kwargs, config.n_envs, config.num_threads,
                                    config.backend, config.device)  # fmt: skip
        elif config.n_workers > 1:
            # use_buffers=False: with shared buffers the main process spin-waits on the
            # workers, stealing a core from them (and from the learner) on a small machine.
            base = ParallelEnv(config.n_workers, env_fn, num_threads=1, use_buffers=False)
        else:
            base = env_fn()
        base.set_seed(seed)
        action_spec = base.action_spec
        obs_dim = base.observation_spec["observation"].shape[-1]
        act_dim = action_spec.shape[-1]
        if config.normalize_obs:
            # Fit on actions like the initial policy's (tanh of N(0, init_std)):
            # ObservationNorm.init_stats would use uniform random actions, whose violent joint
            # velocities give scales far wider than what the policy ever sees.
            def warmup_policy(td: Any) -> Any:
                noise = config.init_std * torch.randn(action_spec.shape, device=base.device)
                return td.set("action", torch.tanh(noise))

            n_warm = max(2, math.ceil(config.obs_norm_steps / config.n_envs))
            warm = base.rollout(n_warm, warmup_policy, break_when_any_done=False)
            flat = warm["observation"].reshape(-1, obs_dim)
            obs_loc, obs_scale = flat.mean(0), flat.std(0).clamp_min(1e-2)
        else:
            obs_loc, obs_scale = torch.zeros(obs_dim), torch.ones(obs_dim)
        env = TransformedEnv(
            base,
            Compose(
                ObservationNorm(obs_loc, obs_scale, in_keys=["observation"], standard_normal=True),
                ClipTransform(in_keys=["observation"], low=-config.obs_clip, high=config.obs_clip),
                RewardSum(),  # ("next", "episode_reward") at done steps: episode returns
                StepCounter(),  # ("next", "step_count"): episode lengths
            ),
        )

        # ---- networks: TanhNormal actor, value critic --------------------------------------
        actor_net = build_mlp(obs_dim, config.hidden_sizes, 2 * act_dim)
        with torch.no_grad():  # near-zero initial mean action: start around the default pose
            actor_net[-1].weight.mul_(0.01)
            actor_net[-1].bias.zero_()
        # bounds of one env (the batched spec repeats them per env)
        low = action_spec.space.low.reshape(-1, act_dim)[0]
        high = action_spec.space.high.reshape(-1, act_dim)[0]
        actor = ProbabilisticActor(
            TensorDictModule(
                nn.Sequential(
                    actor_net,
                    NormalParamExtractor(scale_mapping=f"biased_softplus_{config.init_std}"),
                ),
                in_keys=["observation"],
                out_keys=["loc", "scale"],
            ),
            spec=action_spec,
            in_keys=["loc", "scale"],
            distribution_class=TanhNormal,
            distribution_kwargs={"low": low, "high": high},
            return_log_prob=True,
        ).to(device)
        critic_net = build_mlp(obs_dim, config.hidden_sizes, 1)
        critic = ValueOperator(critic_net, in_keys=["observation"]).to(device)

        # ---- PPO pieces: GAE, clipped loss, optimizer, minibatch sampler --------------------
        fpb = max(config.n_envs, config.frames_per_batch // config.n_envs * config.n_envs)
        n_batches = max(1, math.ceil(total / fpb))
        minibatch = min(config.minibatch_size, fpb)
        advantage = GAE(
            gamma=config.gamma, lmbda=config.gae_lambda, value_network=critic, average_gae=False
        )
        loss_module = ClipPPOLoss(
            actor,
            critic,
            clip_epsilon=config.clip_epsilon,
            entropy_bonus=config.entropy_coef > 0,
            entropy_coeff=config.entropy_coef,
            critic_coeff=config.critic_coef,
            loss_critic_type="l2",
            normalize_advantage=True,
        )
        optim = torch.optim.Adam(loss_module.parameters(), lr=config.learning_rate)
        buffer = ReplayBuffer(
            storage=LazyTensorStorage(fpb, device=device),
            sampler=SamplerWithoutReplacement(),
            batch_size=minibatch,
        )

        # ---- collector (swap for a distributed one here: see the module docstring) ----------
        collector = Collector(
            env,
            actor,
            frames_per_batch=fpb,
            total_frames=n_batches * fpb,
            auto_register_policy_transforms=False,  # the MLP policy keeps no recurrent state
        )

        # ---- training loop -------------------------------------------------------------------
        writer = SummaryWriter(str(out_dir / "tb"))
        writer.add_text("config", _markdown_table(dataclasses.asdict(config)))
        bar = make_progress(n_batches * fpb, f"torchrl-ppo {env_id}", enabled=progress)
        ckpt_dir, next_ckpt = out_dir / "checkpoints", config.checkpoint_every or None
        last: dict[str, float] = {}
        env_steps = 0

        def save_checkpoint() -> None:
            ckpt_dir.mkdir(parents=True, exist_ok=True)
            torch.save(
                {
                    "actor": actor_net.state_dict(),
                    "critic": critic_net.state_dict(),
                    "optimizer": optim.state_dict(),
                    "obs_loc": obs_loc,
                    "obs_scale": obs_scale,
                    "env_steps": env_steps,
                },
                ckpt_dir / f"step_{env_steps}.pt",
            )

        t0 = time.perf_counter()
        try:
            for batch in collector:
                env_steps += batch.numel()
                bar.update(batch.numel())
                scalars = _rollout_scalars(batch)

                # ALGO LOGIC: epochs of clipped-PPO minibatch updates on this batch
                batch = batch.to(device)
                sums: dict[str, float] = {}
                n_updates = 0
                for _ in range(config.epochs):
                    with torch.no_grad():
                        advantage(batch)  # fresh advantages and value targets each pass
                    buffer.extend(batch.reshape(-1))
                    for _ in range(fpb // minibatch):
                        losses = loss_module(buffer.sample())
                        loss = losses["loss_objective"] + losses["loss_critic"]
                        if "loss_entropy" in losses:
                            loss = loss + losses["loss_entropy"]
                        optim.zero_grad()
                        loss.backward()
                        nn.utils.clip_grad_norm_(loss_module.parameters(), config.max_grad_norm)
                        optim.step()
                        for key in _LOSS_NAMES:
                            if key in losses:
                                sums[key] = sums.get(key, 0.0) + float(losses[key].detach().mean())
                        n_updates += 1
                collector.update_policy_weights_()

                # logging
                for key, value in sums.items():
                    scalars[f"losses/{_LOSS_NAMES[key]}"] = value / n_updates
                scalars["perf/steps_per_sec"] = env_steps / (time.perf_counter() - t0)
                for key, value in scalars.items():
                    writer.add_scalar(key, value, env_steps)
                last.update(scalars)
                bar.set_postfix(**progress_postfix(last))
                if next_ckpt and env_steps >= next_ckpt:
                    save_checkpoint()
                    next_ckpt += config.checkpoint_every
        finally:
            bar.close()
            collector.shutdown()
            writer.close()
            if not env.is_closed:
                env.close()
        seconds = time.perf_counter() - t0

        # ---- final policy: actor weights, architecture, normalizer --------------------------
        save_checkpoint()  # the final one too
        write_run_config(out_dir, self.name, env_id, seed, total, config, env_kwargs=env_kwargs,
                         trained_steps=env_steps, seconds=seconds)  # fmt: skip
        policy_dir = out_dir / "policy"
        policy_dir.mkdir(parents=True, exist_ok=True)
        arch = {"obs_dim": obs_dim, "act_dim": act_dim, "hidden_sizes": list(config.hidden_sizes)}
        torch.save(
            {
                "state_dict": {k: v.cpu() for k, v in actor_net.state_dict().items()},
                **arch,
                "obs_loc": obs_loc.cpu(),
                "obs_scale": obs_scale.cpu(),
                "obs_clip": config.obs_clip,
                "action_low": low.cpu(),
                "action_high": high.cpu(),
            },
            policy_dir / WEIGHTS_FILE,
        )
        write_policy_info(
            policy_dir,
            self.name,
            env_id,
            config.obs_mode,
            env_kwargs=env_kwargs,
            architecture={**arch, "activation": "elu", "head": "tanh(loc)"},
            config=dataclasses.asdict(config),
        )
        metrics = {**last, "perf/steps_per_sec": env_steps / max(seconds, 1e-9)}
        return TrainResult(out_dir, policy_dir, env_steps, seconds, metrics)

    def load_policy(self, policy_dir: Path) -> TorchRLPolicy:
        info = read_policy_info(policy_dir)
        return TorchRLPolicy(Path(info["_dir"]), info)


def _rollout_scalars(batch: Any) -> dict[str, float]:
    """The sb3-ppo scalars (see :mod:`~mimic_envs.trainers.rollout_stats`) of one batch."""
    nxt = batch["next"]
    out = {"charts/step_reward": float(nxt["reward"].mean())}
    done = nxt["done"].reshape(-1)
    if done.any():
        out["charts/episode_reward"] = float(nxt["episode_reward"].reshape(-1)[done].mean())
        out["charts/episode_length"] = float(nxt["step_count"].reshape(-1)[done].float().mean())
    metrics = nxt["mimic_metrics"].reshape(-1, len(METRIC_NAMES))
    means = torch.nanmean(metrics, 0)  # NaN: reset rows and diverged steps' errors
    for name, value in zip(METRIC_NAMES, means.tolist(), strict=True):
        if math.isfinite(value):
            out[name] = value
    imitation = [out[f"reward/{n}"] for n in TERM_NAMES if n.startswith("reward_")
                 and f"reward/{n}" in out]  # fmt: skip
    if imitation:
        out["charts/imitation_reward"] = sum(imitation)
    return out


def _markdown_table(values: dict[str, Any]) -> str:
    rows = "\n".join(f"|{k}|{v}|" for k, v in values.items())
    return f"|param|value|\n|-|-|\n{rows}"
