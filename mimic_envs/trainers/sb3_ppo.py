"""``sb3-ppo``: stable-baselines3 PPO on a Mimic env, with observation normalization.

The teacher policy of the paper (PPO on the privileged observation, a symmetric actor-critic).
The paper does not give network sizes; ours are in :class:`SB3PPOConfig`.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import math
import pickle
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from mimic_envs.trainers.adaptive_lr import StepSizeSchedule
from mimic_envs.trainers.base import (
    Trainer,
    TrainResult,
    corrupt_file_error,
    device_problem,
    policy_folder,
    read_policy_info,
    write_policy_info,
)
from mimic_envs.trainers.ppo_config import PPOConfig, fit_minibatch, rollout_sizes
from mimic_envs.trainers.rollout_stats import RolloutStats
from mimic_envs.trainers.run_folder import RunFolder, env_make_id


@dataclass(frozen=True)
class SB3PPOConfig(PPOConfig):
    """Hyperparameters of ``sb3-ppo``: :class:`~mimic_envs.trainers.ppo_config.PPOConfig`
    (the names shared with ``torchrl-ppo``) with SB3's batch defaults. The PPO batch stays
    2048 env steps (64 robots x 32 steps) with 512-step minibatches, as before the shared
    names."""

    num_envs: int = 64
    """Robots in the batched env. Measured on the 2-core development machine while it was
    shared (load average 12-13 on 2 cores, so noisy), 8k-step runs at the same 2048-step
    batch, two alternating runs each: 16 robots x 128 steps (the previous default) -> 879 /
    699 env steps/s, 64 x 32 -> 1612 / 1378, 128 x 16 -> 1399 / 1731; an earlier quieter
    sweep gave 16 -> 3.0k, 32 -> 4.1k, 64 -> 4.3k. 64 and 128 tie within the noise; 64 keeps
    rollouts of 0.64 s per robot, twice 128's."""
    num_steps: int = 32
    """Rollout length per robot between updates (x num_envs = the PPO batch)."""


def make_batched(make_id: str, n: int, num_threads: int | None, env_kwargs: dict[str, Any]) -> Any:
    """``gym.make_vec(make_id, num_envs=n)``: the batched env of every Mimic id."""
    return gym.make_vec(make_id, num_envs=n, vectorization_mode="vector_entry_point",
                        num_threads=num_threads, **env_kwargs)  # fmt: skip


VEC_ENVS = ("batched", "serial", "subproc")
MODEL_FILE, NORM_FILE = "model.zip", "obs_norm.npz"
_LOAD_ERRORS = (AssertionError, RuntimeError, EOFError, OSError, pickle.UnpicklingError,
                zipfile.BadZipFile, ValueError, KeyError, TypeError, AttributeError)  # fmt: skip
"""What ``PPO.load`` and ``np.load`` raise on a truncated, garbage or foreign file."""


class SB3Policy:
    """A trained SB3 PPO policy with its observation normalizer (deterministic actions).

    The normalizer (``obs_norm.npz``) is applied when ``policy.json``'s config says
    ``normalize_obs`` (a folder without a recorded config: when the file is there).
    ``env_kwargs``: the env keyword arguments recorded at training (``obs_mode`` among them).

    Raises:
        FileNotFoundError: ``model.zip``, or the ``obs_norm.npz`` that the config asks for, is
            missing.
        ValueError: one of them is truncated, garbage or not of this format.
    """

    def __init__(self, policy_dir: Path, info: dict[str, Any]) -> None:
        from stable_baselines3 import PPO

        self.env_id: str = info.get("env_id", "")
        self.obs_mode: str = info["obs_mode"]
        self.env_kwargs: dict[str, Any] = {"obs_mode": self.obs_mode,
                                           **(info.get("env_kwargs") or {})}  # fmt: skip
        model = policy_dir / MODEL_FILE
        if not model.is_file():
            raise FileNotFoundError(f"{policy_dir} has a policy.json but no {MODEL_FILE}; copy "
                                    "the whole policy folder of the run")  # fmt: skip
        try:
            self.model = PPO.load(model, device="cpu")
        except _LOAD_ERRORS as exc:
            raise corrupt_file_error(model, exc) from None
        norm = policy_dir / NORM_FILE
        normalized = (info.get("config") or {}).get("normalize_obs", norm.is_file())
        self._mean: np.ndarray | None = None
        if not normalized:
            return
        if not norm.is_file():
            raise FileNotFoundError(
                f"{policy_dir}/policy.json records normalize_obs=true but {NORM_FILE} is "
                "missing; copy the whole policy folder of the run"
            )
        try:
            with np.load(norm) as d:
                self._mean, self._var = d["mean"], d["var"]
                self._clip, self._eps = float(d["clip"]), float(d["epsilon"])
        except _LOAD_ERRORS as exc:
            raise corrupt_file_error(norm, exc) from None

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


@dataclass(frozen=True)
class ConstantStepSize:
    """SB3's ``lr_schedule`` (a function of the remaining progress) that returns ``lr``; a
    class, not a lambda, so that a saved model pickles it."""

    lr: float

    def __call__(self, _progress_remaining: float) -> float:
        return self.lr


class SB3PPOTrainer(Trainer):
    """stable-baselines3 PPO (``mimic train ENV --trainer sb3-ppo``)."""

    name = "sb3-ppo"
    config_class = SB3PPOConfig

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
        overwrite: bool = False,
    ) -> TrainResult:
        import torch
        from stable_baselines3 import PPO
        from stable_baselines3.common.callbacks import BaseCallback
        from stable_baselines3.common.env_util import make_vec_env
        from stable_baselines3.common.logger import configure
        from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize

        from mimic_envs.trainers.sb3_vec_env import MimicSB3VecEnv

        _check(config)
        config = fit_minibatch(config, steps)
        run = RunFolder(
            self.name,
            env_id,
            out_dir,
            config,
            seed=seed,
            steps=steps,
            env_kwargs={"obs_mode": config.obs_mode, **(env_kwargs or {})},
            progress=progress,
            tensorboard=False,
            overwrite=overwrite,
        )  # SB3 writes tb/ itself
        config = run.config
        run.prepare()  # refuses a used folder; the folder changes only at run.open()
        torch.set_num_threads(config.torch_threads)

        # ---- environment: the batched env (or the old per-robot path), VecNormalize --------
        make_id = env_make_id(env_id)
        batched: MimicSB3VecEnv | None = None
        if config.vec_env == "batched":
            batched = MimicSB3VecEnv(make_batched(make_id, config.num_envs, config.num_threads,
                                                  run.env_kwargs))  # fmt: skip
            batched.seed(seed)
            venv: Any = batched
        else:
            subproc = config.vec_env == "subproc" and config.num_envs > 1
            venv = make_vec_env(make_id, n_envs=config.num_envs, seed=seed,
                                vec_env_cls=SubprocVecEnv if subproc else DummyVecEnv,
                                env_kwargs=run.env_kwargs)  # fmt: skip
        if config.normalize_obs or config.normalize_reward:
            venv = VecNormalize(venv, norm_obs=config.normalize_obs,
                                norm_reward=config.normalize_reward, clip_obs=config.obs_clip,
                                gamma=config.gamma)  # fmt: skip

        # ---- PPO: the shared names mapped to SB3's (table in ppo_config) -------------------
        # a budget under one rollout: the shortest rollout covering it; the minibatch divides
        # the rollout (SB3 warns of a truncated one)
        n_steps, minibatch = rollout_sizes(run.total, config.num_envs, config.num_steps,
                                           config.minibatch_size)  # fmt: skip
        model = PPO(
            "MlpPolicy",
            venv,
            n_steps=n_steps,
            batch_size=minibatch,
            n_epochs=config.update_epochs,
            learning_rate=config.learning_rate,
            gamma=config.gamma,
            gae_lambda=config.gae_lambda,
            clip_range=config.clip_coef,
            ent_coef=config.ent_coef,
            vf_coef=config.vf_coef,
            max_grad_norm=config.max_grad_norm,
            target_kl=config.target_kl,
            policy_kwargs={
                "net_arch": {"pi": list(config.hidden_sizes), "vf": list(config.hidden_sizes)},
                "log_std_init": math.log(config.init_std),
                "activation_fn": torch.nn.ELU,
            },
            seed=seed,
            device=config.device,
            verbose=0,
        )
        run.open()  # envs and networks built: the run has started
        model.set_logger(configure(str(run.tb_dir), ["tensorboard", "csv"]))
        stats = RolloutStats()

        def save_policy(folder: Path, env_steps: int) -> None:
            """A policy folder: model.zip, the normalizer (when on) and policy.json."""
            model.save(folder / MODEL_FILE)
            norm = folder / NORM_FILE
            if isinstance(venv, VecNormalize) and venv.norm_obs:
                rms = venv.obs_rms
                np.savez(norm, mean=rms.mean, var=rms.var, clip=venv.clip_obs,
                         epsilon=venv.epsilon)  # fmt: skip
            else:  # never a normalizer that policy.json does not ask for
                norm.unlink(missing_ok=True)
            write_policy_info(folder, self.name, env_id, config.obs_mode,
                              env_kwargs=run.env_kwargs, env_steps=env_steps,
                              config=dataclasses.asdict(config))  # fmt: skip

        def snapshot() -> tuple[dict[str, Any], Any]:
            """Copies of the policy weights and the normalizer (the next rollout and update
            change both in place)."""
            normalized = isinstance(venv, VecNormalize) and venv.norm_obs
            rms = venv.obs_rms.copy() if normalized else None
            return copy.deepcopy(model.policy.state_dict()), rms

        def save_snapshot(folder: Path, snap: tuple[dict[str, Any], Any], env_steps: int) -> None:
            state, rms = snap
            model.policy.load_state_dict(state)
            if rms is not None:
                venv.obs_rms = rms
            save_policy(folder, env_steps)

        step_size = StepSizeSchedule(config.lr_schedule, config.learning_rate, config.desired_kl)
        rollouts_done = [0]  # rollouts collected in full, each followed by an update

        class _Callback(BaseCallback):
            """Per step: statistics, progress, checkpoints, the time budget; per rollout: the
            step size of the next update."""

            def _on_step(self) -> bool:
                rewards = self.locals["rewards"]
                if isinstance(venv, VecNormalize) and venv.norm_reward:
                    rewards = venv.get_original_reward()  # the statistics show the env's reward
                if batched is not None:
                    stats.add_batch(batched.last_info, rewards, self.locals["dones"])
                else:
                    stats.add(self.locals["infos"], rewards, self.locals["dones"])
                run.advance(self.training_env.num_envs)
                return not run.out_of_time()  # SB3 stops learning when this is False

            def _on_rollout_start(self) -> None:
                # a checkpoint holds the weights of the updates so far, so it is named (and
                # scheduled) by the steps trained on, not by the steps collected
                done = trained_steps(rollouts_done[0], n_steps, config.num_envs)
                if done:  # an update has finished: what a Ctrl-C saves
                    run.update_done(snapshot(), done)
                if run.checkpoint_due(done):
                    save_policy(run.checkpoint_folder(done), done)
                # the step size of the update after this rollout, from the progress before it
                # (first update: learning_rate; as CleanRL anneals) and the last update's KL
                # (SB3 writes train/* out only after the rollout: still in the logger here);
                # PPO.train() reads it from lr_schedule
                kl = self.logger.name_to_value.get("train/approx_kl")
                lr = step_size.next(run.progress, None if kl is None else float(kl))
                self.model.lr_schedule = ConstantStepSize(lr)

            def _on_rollout_end(self) -> None:
                rollouts_done[0] += 1
                for key, value in stats.flush().items():
                    self.logger.record(key, value)
                run.last.update(stats.last)
                run.set_postfix()

        # ---- training loop (SB3's) -----------------------------------------------------------
        run.start_clock()  # steps/s and the time budget count from here
        try:
            model.learn(total_timesteps=run.total, callback=_Callback(), progress_bar=False)
        except KeyboardInterrupt:
            interrupted = run.interrupted(save_snapshot)
            _close_after_interrupt(venv)
            raise interrupted from None
        except BaseException:
            venv.close()
            raise
        finally:
            run.close()

        # ---- final checkpoint and policy: model.zip + the observation normalizer ------------
        run.env_steps = trained_steps(rollouts_done[0], n_steps, config.num_envs)
        save_policy(run.checkpoint_folder(), run.env_steps)
        save_policy(run.policy_dir, run.env_steps)
        venv.close()
        return run.finish({**stats.last})

    def load_policy(self, policy_dir: Path) -> SB3Policy:
        folder = policy_folder(policy_dir)
        return SB3Policy(folder, read_policy_info(folder))


def trained_steps(rollouts_done: int, n_steps: int, num_envs: int) -> int:
    """The env steps a run trained on: those of its full rollouts (``n_steps x num_envs``
    each).

    SB3 (``OnPolicyAlgorithm.learn``) updates the policy after every rollout it collects in
    full, the last one included when ``learn()`` ends on its step count; when the time budget
    stops it (the callback returns False) mid-rollout, SB3 leaves before ``train()``, so that
    partial rollout, although counted in ``model.num_timesteps``, was never trained on. The
    count of ``_on_rollout_end`` calls (each followed by an update) is the count of rollouts
    trained on.
    """
    return rollouts_done * n_steps * num_envs


def _close_after_interrupt(venv: Any) -> None:
    """Close the envs after a Ctrl-C, which subprocess workers got too (they may be gone)."""
    with contextlib.suppress(OSError, EOFError):
        venv.close()


def _check(config: SB3PPOConfig) -> None:
    """One clear line for each config value this trainer cannot run with."""
    problem = device_problem(config.device)
    if problem:  # SB3 itself would fall back to the CPU silently
        raise ValueError(f"device {config.device!r}: {problem}")
    if config.vec_env not in VEC_ENVS:
        hint = " ('dummy' is now 'serial')" if config.vec_env == "dummy" else ""
        raise ValueError(f"vec_env must be one of {', '.join(VEC_ENVS)}, got "
                         f"{config.vec_env!r}{hint}")  # fmt: skip
    if config.num_envs < 1 or config.num_steps < 1 or config.init_std <= 0:
        raise ValueError(f"num_envs and num_steps must be >= 1 and init_std > 0, got "
                         f"{config.num_envs}, {config.num_steps}, {config.init_std}")  # fmt: skip
