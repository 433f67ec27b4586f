"""``sb3-ppo``: stable-baselines3 PPO on a Mimic env, with observation normalization.

The teacher policy of the paper (PPO on the privileged observation, a symmetric actor-critic).
The paper does not give network sizes; ours are in :class:`SB3PPOConfig`.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from mimic_envs.trainers.base import (
    Trainer,
    TrainResult,
    write_policy_info,
    write_run_config,
)
from mimic_envs.trainers.rollout_stats import RolloutStats, make_progress, progress_postfix


@dataclass(frozen=True)
class SB3PPOConfig:
    """Hyperparameters of the ``sb3-ppo`` trainer (defaults tuned for a 2-core CPU)."""

    total_steps: int = 2_000_000
    """Environment steps to train for (``--steps`` overrides)."""
    n_envs: int = 16
    """Robots simulated together in one batched env; the PPO batch stays n_envs x n_steps =
    2048. Measured on the 2-core development machine (shared, noisy), 20k steps each:
    8 -> 2.1k, 16 -> 3.0k, 32 -> 4.1k, 64 -> 4.3k env steps/s; 16 keeps a 128-step (2.6 s)
    rollout per robot, which the earlier 1024-step default suggests PPO needs here more than
    the 1.4x of 32 robots with 64-step rollouts."""
    vec_env: str = "batched"
    """``"batched"`` (all robots in one process, :class:`~mimic_envs.envs.MimicVecEnv` on every
    core), ``"subproc"`` (SubprocVecEnv, one process per env: the old path) or ``"dummy"``."""
    num_threads: int | None = None
    """Physics threads of the batched env (None: every usable core)."""
    obs_mode: str = "teacher"
    """Env observation mode the policy sees."""
    n_steps: int = 128
    """Rollout length per env between updates (x n_envs = the PPO batch)."""
    batch_size: int = 512
    """Minibatch size of the PPO update."""
    n_epochs: int = 5
    """Passes over each rollout."""
    learning_rate: float = 3e-4
    """Adam step size."""
    gamma: float = 0.99
    """Discount factor (50 Hz control: a 2 s horizon)."""
    gae_lambda: float = 0.95
    """GAE lambda."""
    clip_range: float = 0.2
    """PPO surrogate clipping."""
    ent_coef: float = 0.0
    """Entropy bonus."""
    vf_coef: float = 0.5
    """Value-loss weight."""
    max_grad_norm: float = 1.0
    """Gradient clipping."""
    target_kl: float | None = 0.03
    """Early-stop an update when the approximate KL exceeds this (None: never)."""
    log_std_init: float = -2.3
    """Initial log standard deviation of the Gaussian policy: exp(-2.3) = 0.1 of the action
    range, small exploration noise as in DeepMimic (the default action scale reaches the whole
    joint range, so 0.1 is already 0.1-0.36 rad; with -1.0 the robot falls within 0.4 s and
    PPO first learns to end episodes)."""
    net_arch: tuple[int, ...] = (256, 256, 128)
    """Hidden layers of actor and critic (our choice: the paper gives no sizes)."""
    normalize_obs: bool = True
    """Running mean/std observation normalization (VecNormalize), saved with the policy."""
    time_budget_s: float | None = None
    """Stop after this much wall-clock training time, s (None: train for all the steps)."""
    checkpoint_every: int = 200_000
    """Save a checkpoint every this many env steps (0: only the final policy)."""
    torch_threads: int = 1
    """Torch intra-op threads in the learner (the env processes use the other cores)."""
    device: str = "cpu"
    """Torch device."""


def make_batched(make_id: str, n: int, num_threads: int | None, env_kwargs: dict[str, Any]) -> Any:
    """``gym.make_vec(make_id, num_envs=n)``: the batched env of every Mimic id."""
    return gym.make_vec(make_id, num_envs=n, vectorization_mode="vector_entry_point",
                        num_threads=num_threads, **env_kwargs)  # fmt: skip


class SB3Policy:
    """A trained SB3 PPO policy with its observation normalizer (deterministic actions)."""

    def __init__(self, policy_dir: Path, info: dict[str, Any]) -> None:
        from stable_baselines3 import PPO

        self.env_id: str = info["env_id"]
        self.obs_mode: str = info["obs_mode"]
        self.model = PPO.load(policy_dir / "model.zip", device="cpu")
        norm = policy_dir / "obs_norm.npz"
        if norm.is_file():
            with np.load(norm) as d:
                self._mean, self._var = d["mean"], d["var"]
                self._clip, self._eps = float(d["clip"]), float(d["epsilon"])
        else:
            self._mean = None

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        """Apply the training-time observation normalization."""
        if self._mean is None:
            return obs
        return np.clip((obs - self._mean) / np.sqrt(self._var + self._eps), -self._clip, self._clip)

    def act(self, obs: np.ndarray) -> np.ndarray:
        action, _ = self.model.predict(
            self.normalize(np.asarray(obs, dtype=np.float32)), deterministic=True
        )
        return np.asarray(action, dtype=np.float32)


class SB3PPOTrainer(Trainer):
    """stable-baselines3 PPO (``mimic train ENV --trainer sb3-ppo``)."""

    name = "sb3-ppo"
    config_class = SB3PPOConfig

    def default_config(self, env_id: str) -> SB3PPOConfig:
        return SB3PPOConfig()

    def train(
        self,
        env_id: str,
        config: SB3PPOConfig,
        out_dir: Path,
        *,
        seed: int = 0,
        steps: int | None = None,
        env_kwargs: dict[str, Any] | None = None,
        progress: bool = True,
    ) -> TrainResult:
        import torch
        from stable_baselines3 import PPO
        from stable_baselines3.common.callbacks import BaseCallback
        from stable_baselines3.common.env_util import make_vec_env
        from stable_baselines3.common.logger import configure
        from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize

        from mimic_envs.trainers.sb3_vec_env import MimicSB3VecEnv

        out_dir = Path(out_dir)
        total = int(steps if steps is not None else config.total_steps)
        config = dataclasses.replace(config, total_steps=total)
        if config.vec_env not in ("batched", "subproc", "dummy"):
            raise ValueError(
                f"vec_env must be 'batched', 'subproc' or 'dummy', got {config.vec_env!r}"
            )
        env_kwargs = {"obs_mode": config.obs_mode, **(env_kwargs or {})}
        write_run_config(out_dir, self.name, env_id, seed, total, config, env_kwargs=env_kwargs)
        torch.set_num_threads(config.torch_threads)

        make_id = env_id if ":" in env_id else f"mimic_envs:{env_id}"
        batched: MimicSB3VecEnv | None = None
        if config.vec_env == "batched":
            batched = MimicSB3VecEnv(make_batched(make_id, config.n_envs, config.num_threads,
                                                  env_kwargs))  # fmt: skip
            batched.seed(seed)
            venv: Any = batched
        else:
            vec_cls = (
                SubprocVecEnv
                if config.vec_env == "subproc" and config.n_envs > 1
                else (DummyVecEnv)
            )
            venv = make_vec_env(make_id, n_envs=config.n_envs, seed=seed, vec_env_cls=vec_cls,
                                env_kwargs=env_kwargs)  # fmt: skip
        if config.normalize_obs:
            venv = VecNormalize(venv, norm_obs=True, norm_reward=False, clip_obs=10.0)
        n_steps = min(config.n_steps, max(8, total // config.n_envs))
        batch = min(config.batch_size, n_steps * config.n_envs)
        model = PPO(
            "MlpPolicy",
            venv,
            n_steps=n_steps,
            batch_size=batch,
            n_epochs=config.n_epochs,
            learning_rate=config.learning_rate,
            gamma=config.gamma,
            gae_lambda=config.gae_lambda,
            clip_range=config.clip_range,
            ent_coef=config.ent_coef,
            vf_coef=config.vf_coef,
            max_grad_norm=config.max_grad_norm,
            target_kl=config.target_kl,
            policy_kwargs={
                "net_arch": {"pi": list(config.net_arch), "vf": list(config.net_arch)},
                "log_std_init": config.log_std_init,
                "activation_fn": torch.nn.ELU,
            },
            seed=seed,
            device=config.device,
            verbose=0,
        )
        model.set_logger(configure(str(out_dir / "tb"), ["tensorboard", "csv"]))
        stats = RolloutStats()
        bar = make_progress(total, f"sb3-ppo {env_id}", enabled=progress)
        ckpt_dir = out_dir / "checkpoints"

        class _Callback(BaseCallback):
            def __init__(self) -> None:
                super().__init__()
                self._next_ckpt = config.checkpoint_every or None

            def _on_step(self) -> bool:
                if batched is not None:
                    stats.add_batch(batched.last_info, self.locals["rewards"], self.locals["dones"])
                else:
                    stats.add(self.locals["infos"], self.locals["rewards"], self.locals["dones"])
                if (
                    config.time_budget_s is not None
                    and time.perf_counter() - t0 > config.time_budget_s
                ):
                    return False  # SB3 stops learning when a callback returns False
                bar.update(self.training_env.num_envs)
                if self._next_ckpt and self.num_timesteps >= self._next_ckpt:
                    ckpt_dir.mkdir(parents=True, exist_ok=True)
                    self.model.save(ckpt_dir / f"step_{self.num_timesteps}.zip")
                    self._next_ckpt += config.checkpoint_every
                return True

            def _on_rollout_end(self) -> None:
                for key, value in stats.flush().items():
                    self.logger.record(key, value)
                bar.set_postfix(**progress_postfix(stats.last))

        t0 = time.perf_counter()
        try:
            model.learn(total_timesteps=total, callback=_Callback(), progress_bar=False)
        except BaseException:
            venv.close()
            raise
        finally:
            bar.close()
        seconds = time.perf_counter() - t0

        policy_dir = out_dir / "policy"
        policy_dir.mkdir(parents=True, exist_ok=True)
        model.save(policy_dir / "model.zip")
        ckpt_dir.mkdir(parents=True, exist_ok=True)
        model.save(ckpt_dir / f"step_{model.num_timesteps}.zip")  # the final one too
        write_run_config(out_dir, self.name, env_id, seed, total, config, env_kwargs=env_kwargs,
                         trained_steps=int(model.num_timesteps), seconds=seconds)  # fmt: skip
        if isinstance(venv, VecNormalize):
            rms = venv.obs_rms
            np.savez(
                policy_dir / "obs_norm.npz",
                mean=rms.mean,
                var=rms.var,
                clip=venv.clip_obs,
                epsilon=venv.epsilon,
            )
        write_policy_info(
            policy_dir,
            self.name,
            env_id,
            config.obs_mode,
            env_kwargs=env_kwargs,
            config=dataclasses.asdict(config),
        )
        venv.close()
        metrics = {**stats.last, "perf/steps_per_sec": model.num_timesteps / max(seconds, 1e-9)}
        return TrainResult(out_dir, policy_dir, int(model.num_timesteps), seconds, metrics)

    def load_policy(self, policy_dir: Path) -> SB3Policy:
        from mimic_envs.trainers.base import read_policy_info

        info = read_policy_info(policy_dir)
        return SB3Policy(Path(info["_dir"]), info)
