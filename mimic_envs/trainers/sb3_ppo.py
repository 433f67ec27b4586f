"""``sb3-ppo``: stable-baselines3 PPO on a Mimic env, with observation normalization.

The teacher policy of the paper (PPO on the privileged observation, a symmetric actor-critic).
The paper does not give network sizes; ours are in :class:`SB3PPOConfig`.

Each policy folder it writes (checkpoints and ``policy/``) holds ``model.zip`` (actor, critic
and Adam state), ``obs_norm.npz`` (what the policy needs of the normalizer) and
``train_state.pt``: the full normalizer state (observation and return statistics with their
counts), the step size and KL of the last update and the update count, from which
``train(..., resume=RUN)`` continues the run. A resumed run restarts the envs' episodes
(their physics state is not saved), seeded by
:func:`~mimic_envs.trainers.run_folder.resume_seed`: it continues the weights, optimizer,
normalizer, step size and step count exactly, and differs from an uninterrupted run only in
the rollouts it samples after the resume point. Its logs continue too: TensorBoard hides
what the interrupted run logged past the resume point (``purge_step``), and ``progress.csv``'s
``time/iterations`` and ``time/time_elapsed`` count on from its last row kept (the time
between that row and the interruption is not counted).

An update that leaves a non-finite loss or weight (too large a ``learning_rate`` or
``max_grad_norm``) stops the run with one line,
:class:`~mimic_envs.trainers.torch_policy.TrainingDiverged`, before anything of it is saved.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import functools
import math
import multiprocessing
import pickle
import re
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from mimic_envs.extras import TRAIN_MODULES, require_modules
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
from mimic_envs.trainers.obs_modes import check_policy_obs_mode, ppo_env_kwargs
from mimic_envs.trainers.ppo_config import PPOConfig, fit_minibatch, rollout_sizes
from mimic_envs.trainers.resume import (
    TRAIN_STATE_FILE,
    read_train_state,
    run_arguments,
    write_train_state,
)
from mimic_envs.trainers.rollout_stats import RolloutStats
from mimic_envs.trainers.run_folder import RunFolder, env_make_id
from mimic_envs.trainers.sb3_logger import continue_csv, sb3_logger
from mimic_envs.trainers.script_guard import refuse_unguarded_workers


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


def _checked_torch_run(train: Callable[..., TrainResult]) -> Callable[..., TrainResult]:
    """``train`` after the up-front check of the ``[train]`` extra and inside
    :func:`~mimic_envs.trainers.torch_policy.keep_torch_settings` (the caller's torch
    threads and random streams, back after the run); torch is imported only when it runs,
    as this module loads without it."""

    @functools.wraps(train)
    def checked(self: Any, *args: Any, **kwargs: Any) -> TrainResult:
        require_modules(f"trainer {self.name!r}", TRAIN_MODULES)  # before any work
        from mimic_envs.trainers.torch_policy import keep_torch_settings

        with keep_torch_settings():
            return train(self, *args, **kwargs)

    return checked


class SB3PPOTrainer(Trainer):
    """stable-baselines3 PPO (``mimic train ENV --trainer sb3-ppo``)."""

    name = "sb3-ppo"
    config_class = SB3PPOConfig

    @_checked_torch_run
    def train(
        self,
        env_id: str,
        config: SB3PPOConfig | None,
        out_dir: Path,
        *,
        seed: int = 0,
        steps: int | None = None,
        env_kwargs: dict[str, Any] | None = None,
        progress: bool = True,
        overwrite: bool = False,
        resume: str | Path | None = None,
    ) -> TrainResult:
        import torch
        from stable_baselines3 import PPO
        from stable_baselines3.common.callbacks import BaseCallback
        from stable_baselines3.common.env_util import make_vec_env
        from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize

        from mimic_envs.trainers.sb3_vec_env import MimicSB3VecEnv
        from mimic_envs.trainers.torch_policy import (
            TrainingDiverged,
            check_update,
            diverged_error,
        )

        point, config, seed, steps, env_kwargs = run_arguments(
            self,
            env_id,
            config,
            out_dir,
            seed=seed,
            steps=steps,
            env_kwargs=env_kwargs,
            resume=resume,
            overwrite=overwrite,
        )
        _check(config)
        env_kwargs = ppo_env_kwargs(config, env_kwargs)  # obs_mode: the config's
        config = fit_minibatch(config, steps)
        start = point.trained_steps if point else 0
        run = RunFolder(
            self.name,
            env_id,
            out_dir,
            config,
            seed=seed,
            steps=steps,
            env_kwargs=env_kwargs,
            progress=progress,
            tensorboard=False,
            overwrite=overwrite,
            resumed_from=start,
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
            batched.seed(run.stream_seed)
            venv: Any = batched
        else:
            subproc = config.vec_env == "subproc" and config.num_envs > 1
            venv = make_vec_env(make_id, n_envs=config.num_envs, seed=run.stream_seed,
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
            seed=run.stream_seed,
            device=config.device,
            verbose=0,
        )
        step_size = StepSizeSchedule(config.lr_schedule, config.learning_rate, config.desired_kl)
        last_kl = None
        if point is not None:
            last_kl = _restore(model, venv, step_size, point.folder, config.device)
        run.open()  # envs and networks built: the run has started
        model.set_logger(sb3_logger(run.tb_dir, start, run.progress_rows[1]))
        continue_csv(model.logger, *run.progress_rows)
        stats = RolloutStats()

        @run.policy_writer  # each policy folder written whole
        def save_policy(folder: Path, env_steps: int, kl: float | None = None) -> None:
            """A policy folder: model.zip, the normalizer (when on), train_state.pt (``kl``:
            the last update's) and policy.json."""
            model.save(folder / MODEL_FILE)
            write_train_state(folder, _train_state(model, venv, step_size.lr, kl))
            norm = folder / NORM_FILE
            if isinstance(venv, VecNormalize) and venv.norm_obs:
                rms = venv.obs_rms
                np.savez(norm, mean=rms.mean, var=rms.var, clip=venv.clip_obs,
                         epsilon=venv.epsilon)  # fmt: skip
            else:  # never a normalizer that policy.json does not ask for
                norm.unlink(missing_ok=True)
            write_policy_info(folder, self.name, env_id, config.obs_mode,
                              env_kwargs=run.env_kwargs, env_steps=env_steps,
                              reference=run.reference,
                              config=dataclasses.asdict(config))  # fmt: skip

        def snapshot(kl: float | None) -> dict[str, Any]:
            """Copies of the policy weights, the optimizer, the normalizer and the update
            count (the next rollout and update change them in place), and ``kl``."""
            rms = {}
            if isinstance(venv, VecNormalize):
                rms = {k: copy.deepcopy(v) for k, v in vars(venv).items()
                       if k in ("obs_rms", "ret_rms")}  # fmt: skip
            return {"policy": copy.deepcopy(model.policy.state_dict()),
                    "optimizer": copy.deepcopy(model.policy.optimizer.state_dict()),
                    "n_updates": model._n_updates, "lr": step_size.lr, "kl": kl,
                    **rms}  # fmt: skip

        def save_snapshot(folder: Path, snap: dict[str, Any], env_steps: int) -> None:
            model.policy.load_state_dict(snap["policy"])
            model.policy.optimizer.load_state_dict(snap["optimizer"])
            model._n_updates, step_size.lr = snap["n_updates"], snap["lr"]
            for name in ("obs_rms", "ret_rms"):
                if name in snap:
                    setattr(venv, name, snap[name])
            model.num_timesteps = env_steps  # model.zip's count: the update saved, not the live
            save_policy(folder, env_steps, snap["kl"])

        rollouts_done = [0]  # rollouts collected in full, each followed by an update

        def check_last_update() -> None:
            """Stop (TrainingDiverged) when the last update left a non-finite loss or
            weight, before anything of it is saved."""
            logged = model.logger.name_to_value
            losses = {k[6:]: float(logged[k]) for k in _OBJECTIVE if k in logged}
            done = start + trained_steps(rollouts_done[0], n_steps, config.num_envs)
            check_update(self.name, rollouts_done[0], done, losses, [("policy", model.policy)])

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
                done = start + trained_steps(rollouts_done[0], n_steps, config.num_envs)
                if done > start:
                    check_last_update()
                # the last update's KL (SB3 writes train/* out only after the rollout: still
                # in the logger here; a resumed run's first rollout: the checkpoint's)
                logged = self.logger.name_to_value.get("train/approx_kl")
                kl = last_kl if logged is None else float(logged)
                if done > start:  # an update has finished: what a Ctrl-C saves
                    run.update_done(snapshot(kl), done)
                if run.checkpoint_due(done):
                    save_policy(run.checkpoint_folder(done), done, kl)
                # the step size of the update after this rollout, from the progress before it
                # (first update: learning_rate; as CleanRL anneals) and the last update's KL;
                # PPO.train() reads it from lr_schedule
                lr = step_size.next(run.progress, kl)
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
            # a resumed run: SB3 counts on from the steps trained (reset_num_timesteps=False
            # adds them to total_timesteps) and resets the envs (_last_obs is None)
            model.num_timesteps = start
            model.learn(total_timesteps=run.total - start, callback=_Callback(),
                        progress_bar=False, reset_num_timesteps=not start)  # fmt: skip
            if rollouts_done[0]:
                check_last_update()  # the last update is followed by no rollout start
        except KeyboardInterrupt:
            interrupted = run.interrupted(save_snapshot)
            _close_after_interrupt(venv)
            raise interrupted from None
        except ValueError as exc:
            run.failed()  # no checkpoint yet: the earlier run is back
            venv.close()
            problem = None if isinstance(exc, TrainingDiverged) else _distribution_problem(exc)
            if problem is None or not rollouts_done[0]:
                raise
            # torch.distributions refused the policy's output (NaN or inf) in the last update
            # (or the rollout after it, from huge weights): that update diverged
            done = start + trained_steps(rollouts_done[0], n_steps, config.num_envs)
            raise diverged_error(self.name, rollouts_done[0], done, problem) from None
        except BaseException:
            run.failed()  # no checkpoint yet: the earlier run is back
            venv.close()
            raise
        finally:
            run.close()
            model.logger.close()  # tb/progress.csv and the TensorBoard events file

        # ---- final checkpoint and policy: model.zip + the observation normalizer ------------
        run.env_steps = start + trained_steps(rollouts_done[0], n_steps, config.num_envs)
        logged = model.logger.name_to_value.get("train/approx_kl")
        kl = last_kl if logged is None else float(logged)
        save_policy(run.checkpoint_folder(), run.env_steps, kl)
        save_policy(run.policy_dir, run.env_steps, kl)
        venv.close()
        return run.finish({**stats.last})

    def load_policy(self, policy_dir: Path) -> SB3Policy:
        require_modules(f"an {self.name} policy", TRAIN_MODULES)
        folder = policy_folder(policy_dir)
        return SB3Policy(folder, read_policy_info(folder))


_OBJECTIVE = ("train/policy_gradient_loss", "train/value_loss", "train/entropy_loss")
"""The losses SB3's update minimizes (its logger's names): a non-finite one means it diverged."""
_DISTRIBUTION_ERROR = re.compile(r"Expected parameter (\w+) .* of distribution (\w+)", re.S)
"""The ValueError of torch.distributions on a parameter out of its range (NaN, inf)."""


def _distribution_problem(exc: ValueError) -> str | None:
    """``"the policy output an invalid action scale"`` for torch.distributions' ValueError on
    a non-finite policy output (its message is several lines and a tensor), else None."""
    match = _DISTRIBUTION_ERROR.search(str(exc))
    if match is None:
        return None
    return f"the policy output an invalid action {match.group(1)}"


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


def _train_state(model: Any, venv: Any, lr: float, kl: float | None) -> dict[str, Any]:
    """What resuming needs beyond model.zip: the normalizer's full state (observation and
    return statistics with their counts), the step size and KL of the last update, the
    update count."""
    from stable_baselines3.common.vec_env import VecNormalize

    state: dict[str, Any] = {"format": 1, "lr": float(lr), "n_updates": int(model._n_updates),
                             "kl": math.nan if kl is None else float(kl)}  # fmt: skip
    if isinstance(venv, VecNormalize):
        for name in ("obs_rms", "ret_rms"):
            rms = vars(venv).get(name)  # no obs_rms without norm_obs (getattr: the env's)
            if rms is None:
                continue
            state[name] = {"mean": _float64_tensor(rms.mean), "var": _float64_tensor(rms.var),
                           "count": float(rms.count)}  # fmt: skip
    return state


def _float64_tensor(values: Any) -> Any:
    """``values`` as a float64 torch tensor (a train state loads with ``weights_only``)."""
    import torch

    return torch.as_tensor(np.asarray(values, dtype=np.float64))


def _restore(model: Any, venv: Any, step_size: StepSizeSchedule, folder: Path,
             device: str) -> float | None:  # fmt: skip
    """Load a checkpoint's weights, optimizer, normalizer and step size into the freshly
    built ``model`` and ``venv``; the last update's KL (None: not recorded)."""
    from stable_baselines3.common.vec_env import VecNormalize

    state = read_train_state(folder)
    try:
        model.set_parameters(str(folder / MODEL_FILE), exact_match=True, device=device)
    except _LOAD_ERRORS as exc:
        raise corrupt_file_error(folder / MODEL_FILE, exc) from None
    model._n_updates = int(state.get("n_updates", 0))
    model._last_obs = None  # learn() resets the envs
    step_size.lr = float(state.get("lr", step_size.lr))
    if isinstance(venv, VecNormalize):
        for name in ("obs_rms", "ret_rms"):
            saved, rms = state.get(name), vars(venv).get(name)
            if rms is None:
                continue
            if saved is None:
                raise ValueError(f"{folder}/{TRAIN_STATE_FILE} has no {name} (normalize_obs or "
                                 "normalize_reward changed?); train a new run")  # fmt: skip
            rms.mean = saved["mean"].numpy().astype(rms.mean.dtype)
            rms.var = saved["var"].numpy().astype(rms.var.dtype)
            rms.count = float(saved["count"])
    kl = float(state.get("kl", math.nan))
    return kl if math.isfinite(kl) else None


def _close_after_interrupt(venv: Any) -> None:
    """Close the envs after a Ctrl-C, which subprocess workers got too (they may be gone)."""
    with contextlib.suppress(OSError, EOFError):
        venv.close()


def _check(config: SB3PPOConfig) -> None:
    """One clear line for each config value this trainer cannot run with."""
    check_policy_obs_mode("sb3-ppo", config.obs_mode)  # before any env is made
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
    if config.vec_env == "subproc" and config.num_envs > 1:  # SubprocVecEnv: no fork
        start = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
        refuse_unguarded_workers('vec_env="subproc"', start, 'vec_env="batched"')
