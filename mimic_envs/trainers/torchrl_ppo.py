"""``torchrl-ppo``: PPO on a Mimic env built from torchrl's own components.

The same algorithm as ``sb3-ppo`` (the paper's privileged teacher), with the same
hyperparameter names (:mod:`~mimic_envs.trainers.ppo_config`), written with torchrl:
``GymWrapper`` around ``gym.make_vec`` (:mod:`~mimic_envs.trainers.torchrl_env`; the old
per-robot ``SerialEnv`` / ``ParallelEnv`` with ``vec_env="serial"`` / ``"subproc"``), a
``Collector``, a ``ProbabilisticActor`` with a ``TanhNormal`` head, a ``ValueOperator``,
``GAE``, ``ClipPPOLoss`` and a replay buffer with ``SamplerWithoutReplacement`` for the
minibatches. The observation normalizer is fixed (fitted on a warm-up rollout) and is the
first layer of both networks. :meth:`TorchRLPPOTrainer.train` reads top to bottom like a
CleanRL script.

Scaling past one machine: the only line to change is the ``Collector(...)`` call in the
"collector" section of :meth:`TorchRLPPOTrainer.train`. Pass ``backend="ray"`` (a
``torchrl.collectors.distributed.RayCollector``), ``backend="rpc"`` (``RPCCollector``) or
``backend="distributed"`` (``DistributedCollector``, torch.distributed over TCP/NCCL, with
``launcher="submitit"`` for SLURM) together with ``num_collectors=N`` and ``sync=True``, or
construct one of those classes from ``torchrl.collectors.distributed`` directly; each remote
worker then builds its own env with :func:`~mimic_envs.trainers.torchrl_env.make_env_fn` (a
picklable ``functools.partial``, given the reward terms the trainer's ``mimic_metrics`` names
so that every worker reports the same ones; the normalizer lives in the policy, so every
worker's policy normalizes alike). The training loop already calls
``collector.update_policy_weights_()`` after every update, which is how those collectors
ship the new actor weights to their workers; nothing else in the loop changes.

Resuming: each policy folder it writes (checkpoints and ``policy/``) holds, beside the actor
(``actor.pt``, with the fixed normalizer), ``train_state.pt``: the critic, the Adam state, the
return scaler's statistics and the step size and KL of the last update. ``train(...,
resume=RUN)`` rebuilds the same networks from them (no warm-up refit of the normalizer) and
continues at the steps trained; the envs restart their episodes (their physics state is not
saved), seeded by :func:`~mimic_envs.trainers.run_folder.resume_seed`, so a resumed run
differs from an uninterrupted one only in the rollouts it samples after the resume point.

An update that leaves a non-finite loss or weight (too large a ``learning_rate`` or
``max_grad_norm``) stops the run with one line,
:class:`~mimic_envs.trainers.torch_policy.TrainingDiverged`, before anything of it is saved:
the last checkpoint stays the latest.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import multiprocessing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from torch import nn

from mimic_envs.trainers.adaptive_lr import StepSizeSchedule
from mimic_envs.trainers.base import (
    Trainer,
    TrainResult,
    corrupt_file_error,
    device_problem,
)
from mimic_envs.trainers.networks import Standardize, build_mlp
from mimic_envs.trainers.obs_modes import check_policy_obs_mode, ppo_env_kwargs
from mimic_envs.trainers.ppo_config import PPOConfig, fit_minibatch, rollout_sizes
from mimic_envs.trainers.resume import (
    read_train_state,
    run_arguments,
    write_train_state,
)
from mimic_envs.trainers.return_scaler import ReturnScaler
from mimic_envs.trainers.run_folder import RunFolder, TrainingInterrupted
from mimic_envs.trainers.script_guard import refuse_unguarded_workers
from mimic_envs.trainers.torch_policy import (
    TorchMLPPolicy,
    check_update,
    keep_torch_settings,
    load_torch_policy,
    policy_weights,
    save_torch_policy,
)
from mimic_envs.trainers.torchrl_env import EpisodeCounter, QuietTorchRL, make_training_env

WEIGHTS_FILE = "actor.pt"
VEC_ENVS = ("batched", "serial", "subproc")
_LOSS_NAMES = {
    "loss_objective": "policy_loss",
    "loss_critic": "value_loss",
    "loss_entropy": "entropy_loss",
    "entropy": "entropy",
    "kl_approx": "approx_kl",
    "clip_fraction": "clipfrac",
    "explained_variance": "explained_variance",
}
"""ClipPPOLoss outputs logged as ``losses/<name>``: CleanRL's names (``policy_loss``,
``value_loss``, ``entropy``, ``approx_kl``, ``clipfrac``, ``explained_variance``), and
``entropy_loss`` (the weighted entropy term, -ent_coef x entropy, as SB3 names it) which
CleanRL does not log (``entropy`` and ``entropy_loss`` only when ``ent_coef`` > 0)."""
_OBJECTIVE = ("loss_objective", "loss_critic", "loss_entropy")
"""The losses an update minimizes: a non-finite one means it diverged."""


@dataclass(frozen=True)
class TorchRLPPOConfig(PPOConfig):
    """Hyperparameters of ``torchrl-ppo``: :class:`~mimic_envs.trainers.ppo_config.PPOConfig`
    (the names shared with ``sb3-ppo``) with torchrl's batch defaults and two fields of its
    own. The PPO batch stays 4096 env steps (64 robots x 64 steps) with 1024-step minibatches,
    as before the shared names; ``target_kl`` is off by default (it was never used here)."""

    num_envs: int = 64
    """Robots in the batched env. Measured on the 2-core development machine while it was
    shared (load average 13-16 on 2 cores, so +-50 %), 16k-step runs at the same 4096-step
    batch, two alternating runs each: 32 robots x 128 steps -> 348 / 398 env steps/s,
    64 x 64 -> 309 / 622, 128 x 32 -> 500 / 609. 64 and 128 tie within that noise; 64 keeps
    rollouts of 1.3 s per robot, twice 128's."""
    num_steps: int = 64
    """Rollout length per robot between updates (x num_envs = ``frames_per_batch``)."""
    minibatch_size: int = 1024
    """Minibatch size of the PPO update."""
    target_kl: float | None = None
    """Stop an update's epochs once the approximate KL exceeds 1.5 x this (None: never)."""
    num_workers: int = 1
    """``vec_env="subproc"`` only: worker processes of the ``ParallelEnv`` (each steps a
    ``SerialEnv`` of ``num_envs / num_workers`` envs)."""
    obs_norm_steps: int = 2000
    """Warm-up env steps whose observations fit the fixed normalizer (actions tanh of
    N(0, init_std), like the initial policy's)."""
    backend: str = "mujoco"
    """Physics of the batched env: ``"mujoco"`` (CPU) or ``"warp"`` (MuJoCo Warp on ``device``:
    observations, collector, GAE, loss and optimizer all on that device; ``gpu`` extra)."""


class TorchRLPPOTrainer(Trainer):
    """torchrl PPO (``mimic train ENV --trainer torchrl-ppo``); see the module docstring."""

    name = "torchrl-ppo"
    config_class = TorchRLPPOConfig

    @keep_torch_settings()  # the caller's torch threads and validation, back after the run
    def train(
        self,
        env_id: str,
        config: TorchRLPPOConfig | None,
        out_dir: Path,
        *,
        seed: int = 0,
        steps: int | None = None,
        env_kwargs: dict[str, Any] | None = None,
        progress: bool = True,
        overwrite: bool = False,
        resume: str | Path | None = None,
    ) -> TrainResult:
        # torchrl is imported here so that loading a policy (and listing trainers) needs none.
        from tensordict.nn import NormalParamExtractor, TensorDictModule
        from torchrl.collectors import Collector
        from torchrl.data import LazyTensorStorage, ReplayBuffer
        from torchrl.data.replay_buffers.samplers import SamplerWithoutReplacement
        from torchrl.modules import ProbabilisticActor, TanhNormal, ValueOperator
        from torchrl.objectives import ClipPPOLoss
        from torchrl.objectives.value import GAE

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
        start = point.trained_steps if point else 0
        _check(config)
        env_kwargs = ppo_env_kwargs(config, env_kwargs)  # obs_mode: the config's
        config = fit_minibatch(config, steps)  # never more than one rollout (else no update runs)
        run = RunFolder(self.name, env_id, out_dir, config, seed=seed, steps=steps,
                        env_kwargs=env_kwargs,
                        progress=progress, overwrite=overwrite,
                        resumed_from=start)  # fmt: skip
        config = run.config
        # a budget under one rollout: the shortest rollout covering it (as sb3-ppo); the
        # minibatch divides the rollout (no frames left out of an epoch)
        num_steps, minibatch = rollout_sizes(run.total, config.num_envs, config.num_steps,
                                             config.minibatch_size)  # fmt: skip
        fpb = config.num_envs * num_steps  # frames per batch
        n_batches = max(1, math.ceil((run.total - start) / fpb))
        run.prepare()  # refuses a used folder; the folder changes only at run.open()
        torch.set_num_threads(config.torch_threads)
        # Argument validation of torch.distributions costs more than the MLP at small batches.
        torch.distributions.Distribution.set_default_validate_args(False)
        device = torch.device(config.device)

        # ---- environment: the batched env (or the old per-robot path) ----------------------
        if config.backend != "mujoco" and config.vec_env != "batched":
            raise ValueError(f'backend={config.backend!r} needs vec_env="batched"')
        # metrics: the names of its info["mimic_metrics"] (the reward terms the env reports)
        env, metrics = make_training_env(env_id, run.env_kwargs, config.vec_env, config.num_envs,
                                         num_workers=config.num_workers,
                                         num_threads=config.num_threads, backend=config.backend,
                                         device=config.device)  # fmt: skip
        env.set_seed(run.stream_seed)
        action_spec = env.action_spec
        obs_dim = env.observation_spec["observation"].shape[-1]
        act_dim = action_spec.shape[-1]
        low = action_spec.space.low.reshape(-1, act_dim)[0]  # bounds of one robot
        high = action_spec.space.high.reshape(-1, act_dim)[0]

        # ---- fixed observation normalizer, the first layer of both networks ----------------
        obs_loc, obs_scale = torch.zeros(obs_dim), torch.ones(obs_dim)
        saved_actor = _saved_actor(point.folder) if point else None
        if saved_actor is not None:  # the run's own normalizer, not a refit
            obs_loc, obs_scale = saved_actor["obs_loc"], saved_actor["obs_scale"]
        elif config.normalize_obs:
            obs_loc, obs_scale = _fit_normalizer(env, config)
        norm = Standardize(obs_loc, obs_scale, config.obs_clip)

        # ---- networks: TanhNormal actor, value critic --------------------------------------
        actor_net = build_mlp(obs_dim, config.hidden_sizes, 2 * act_dim)
        with torch.no_grad():  # near-zero initial mean action: start around the default pose
            actor_net[-1].weight.mul_(0.01)
            actor_net[-1].bias.zero_()
        if saved_actor is not None:
            actor_net.load_state_dict(saved_actor["state_dict"])
        actor = ProbabilisticActor(
            TensorDictModule(
                nn.Sequential(
                    norm,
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
        state = read_train_state(point.folder) if point else None
        if state is not None:
            critic_net.load_state_dict(state["critic"])
        critic = ValueOperator(nn.Sequential(norm, critic_net), in_keys=["observation"])
        critic = critic.to(device)

        # ---- PPO pieces: GAE, clipped loss, optimizer, minibatch sampler --------------------
        advantage = GAE(
            gamma=config.gamma, lmbda=config.gae_lambda, value_network=critic, average_gae=False
        )
        loss_module = ClipPPOLoss(
            actor,
            critic,
            clip_epsilon=config.clip_coef,
            entropy_bonus=config.ent_coef > 0,
            entropy_coeff=config.ent_coef,
            critic_coeff=config.vf_coef,
            loss_critic_type="l2",
            normalize_advantage=True,
        )
        optim = torch.optim.Adam(loss_module.parameters(), lr=config.learning_rate)
        step_size = StepSizeSchedule(config.lr_schedule, config.learning_rate, config.desired_kl)
        scale_reward = ReturnScaler(config.gamma) if config.normalize_reward else None
        last = {"lr": config.learning_rate, "kl": math.nan}  # of the last update
        if state is not None:
            optim.load_state_dict(state["optimizer"])
            if scale_reward is not None:
                _load_scaler(scale_reward, state["return_scaler"])
            # the step size of the first update, as the run would have chosen it going on
            last = {"lr": float(state["lr"]), "kl": float(state["kl"])}
            step_size.lr = last["lr"]
            kl = last["kl"] if math.isfinite(last["kl"]) else None
            for group in optim.param_groups:
                group["lr"] = step_size.next(run.progress, kl)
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
            track_traj_ids=False,  # nothing here splits trajectories: skip the per-step ids
        )

        def weights() -> dict[str, Any]:
            """The policy file's dict: the actor's weights, architecture, normalizer."""
            return policy_weights(actor_net, head="tanh", obs_loc=obs_loc, obs_scale=obs_scale,
                                  obs_clip=config.obs_clip, hidden_sizes=config.hidden_sizes,
                                  action_low=low, action_high=high)  # fmt: skip

        def train_state() -> dict[str, Any]:
            """What resuming needs beyond the actor (:data:`~mimic_envs.trainers.base.
            TRAIN_STATE_FILE`)."""
            scaler = _scaler_state(scale_reward) if scale_reward is not None else None
            return {"format": 1, "critic": {k: v.detach().cpu() for k, v in
                                            critic_net.state_dict().items()},
                    "optimizer": optim.state_dict(), "return_scaler": scaler,
                    "lr": last["lr"], "kl": last["kl"]}  # fmt: skip

        @run.policy_writer  # each policy folder written whole
        def save_policy(folder: Path, saved: tuple[dict, dict] | None = None,
                        env_steps: int | None = None) -> None:  # fmt: skip
            """A policy folder: ``saved`` (default the current :func:`weights` and
            :func:`train_state`), policy.json."""
            actor_weights, resume_state = saved or (weights(), train_state())
            write_train_state(folder, resume_state)
            save_torch_policy(folder, WEIGHTS_FILE, actor_weights, trainer=self.name,
                              env_id=env_id, obs_mode=config.obs_mode,
                              env_kwargs=run.env_kwargs, reference=run.reference,
                              env_steps=run.env_steps if env_steps is None else env_steps,
                              config=dataclasses.asdict(config))  # fmt: skip

        # ---- training loop -------------------------------------------------------------------
        episodes = EpisodeCounter(metrics)
        run.open(bar_total=start + n_batches * fpb)  # envs and networks built: the run has started
        quiet = QuietTorchRL().attach()  # no torchrl INFO line over the progress bar
        stopped: TrainingInterrupted | None = None
        updates_done = 0
        try:
            for batch in collector:
                run.advance(batch.numel())
                scalars = episodes.update(batch)

                # ALGO LOGIC: advantages once per batch (as SB3 and CleanRL), then epochs of
                # clipped-PPO minibatch updates
                batch = batch.to(device)
                if scale_reward is not None:
                    nxt = batch["next"]
                    nxt["reward"] = scale_reward(nxt["reward"].reshape(-1, batch.shape[-1]),
                                                 nxt["done"].reshape(-1, batch.shape[-1])
                                                 ).reshape(nxt["reward"].shape)  # fmt: skip
                with torch.no_grad():
                    advantage(batch)
                buffer.extend(batch.reshape(-1))
                sums: dict[str, float] = {}
                n_updates = 0
                epoch_kls: list[float] = []
                for _ in range(config.update_epochs):
                    epoch_kls = []
                    for _ in range(fpb // minibatch):
                        losses = loss_module(buffer.sample())
                        kl = float(losses["kl_approx"].detach().mean())
                        epoch_kls.append(kl)
                        if config.target_kl is not None and kl > 1.5 * config.target_kl:
                            break  # SB3's early stop: this minibatch is not applied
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
                    else:
                        continue
                    break
                # a diverged update stops the run here, before it reaches the collector or
                # any saved folder (the last checkpoint stays the latest)
                check_update(self.name, updates_done + 1, run.env_steps,
                             {_LOSS_NAMES[k]: sums[k] / max(n_updates, 1) for k in _OBJECTIVE
                              if k in sums},
                             [("actor", actor_net), ("critic", critic_net)])  # fmt: skip
                updates_done += 1
                collector.update_policy_weights_()
                # the step size of the next update, from the last epoch's KL (as SB3 logs it;
                # torchrl's kl_approx is the mean log-ratio, SB3's the (r - 1) - log r form)
                scalars["train/learning_rate"] = optim.param_groups[0]["lr"]  # the one used
                kl = sum(epoch_kls) / len(epoch_kls) if epoch_kls else None
                last = {"lr": scalars["train/learning_rate"], "kl": math.nan if kl is None else kl}
                lr = step_size.next(run.progress, kl)
                for group in optim.param_groups:
                    group["lr"] = lr
                run.update_done(copy.deepcopy((weights(), train_state())))  # what Ctrl-C saves

                # logging, checkpoints, time budget
                for key, value in sums.items():
                    scalars[f"losses/{_LOSS_NAMES[key]}"] = value / max(n_updates, 1)
                run.log(scalars)
                if run.checkpoint_due():
                    save_policy(run.checkpoint_folder())
                if run.out_of_time():
                    break
        except KeyboardInterrupt:
            stopped = run.interrupted(save_policy)  # the last finished update, saved
        except BaseException:
            run.failed()  # no checkpoint yet: the earlier run is back
            raise
        finally:
            quiet.detach()
            _shut_down(collector, env, after_interrupt=stopped is not None)
            run.close()
        if stopped is not None:
            raise stopped

        # ---- final checkpoint and policy: actor weights, architecture, normalizer ----------
        save_policy(run.checkpoint_folder())
        save_policy(run.policy_dir)
        return run.finish()

    def load_policy(self, policy_dir: Path) -> TorchMLPPolicy:
        return load_torch_policy(policy_dir)


def _shut_down(collector: Any, env: Any, after_interrupt: bool) -> None:
    """Stop the collector and close the env; after a Ctrl-C, which subprocess workers got
    too, a worker already gone is no error."""
    try:
        collector.shutdown()
        if not env.is_closed:
            env.close()
    except (OSError, EOFError, RuntimeError):
        if not after_interrupt:
            raise


def _check(config: TorchRLPPOConfig) -> None:
    """One clear line for each config value this trainer cannot run with."""
    check_policy_obs_mode("torchrl-ppo", config.obs_mode)  # before any env is made
    problem = device_problem(config.device)
    if problem:
        raise ValueError(f"device {config.device!r}: {problem}")
    if config.vec_env not in VEC_ENVS:
        hint = " ('dummy' is now 'serial')" if config.vec_env == "dummy" else ""
        raise ValueError(f"vec_env must be one of {', '.join(VEC_ENVS)}, got "
                         f"{config.vec_env!r}{hint}")  # fmt: skip
    if config.num_envs < 1 or config.num_steps < 1:
        raise ValueError(f"num_envs and num_steps must be >= 1, got {config.num_envs} and "
                         f"{config.num_steps}")  # fmt: skip
    if config.vec_env == "subproc" and (
        config.num_workers < 1 or config.num_envs % config.num_workers
    ):
        raise ValueError(
            f"num_envs ({config.num_envs}) must be a positive multiple of num_workers "
            f"({config.num_workers}); e.g. --set num_envs=16 --set num_workers=2"
        )
    if config.vec_env == "subproc":  # the ParallelEnv's start method: torchrl's choice
        start = multiprocessing.get_start_method(allow_none=True) or "spawn"
        refuse_unguarded_workers('vec_env="subproc"', start, 'vec_env="batched"')


def _saved_actor(folder: Path) -> dict[str, Any]:
    """The actor weights file of a policy folder (state_dict and normalizer)."""
    path = folder / WEIGHTS_FILE
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except (RuntimeError, EOFError, OSError) as exc:
        raise corrupt_file_error(path, exc) from None


# ReturnScaler keeps its statistics private; these two are its whole resumable state (the
# per-robot running returns restart with the episodes).
def _scaler_state(scaler: ReturnScaler) -> dict[str, float]:
    return {"count": float(scaler._count), "mean": scaler._mean, "m2": scaler._m2}


def _load_scaler(scaler: ReturnScaler, state: dict[str, float] | None) -> None:
    if state is not None:
        scaler._count, scaler._mean, scaler._m2 = int(state["count"]), state["mean"], state["m2"]


def _fit_normalizer(env: Any, config: TorchRLPPOConfig) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean and std of a warm-up rollout's observations.

    Its actions are like the initial policy's (tanh of N(0, init_std)): ObservationNorm's
    uniform random actions give violent joint velocities and scales far wider than what the
    policy ever sees.
    """
    shape = env.action_spec.shape

    def warmup_policy(td: Any) -> Any:
        noise = config.init_std * torch.randn(shape, device=env.device)
        return td.set("action", torch.tanh(noise))

    n_warm = max(2, math.ceil(config.obs_norm_steps / config.num_envs))
    warm = env.rollout(n_warm, warmup_policy, break_when_any_done=False)
    flat = warm["observation"].reshape(-1, warm["observation"].shape[-1])
    return flat.mean(0), flat.std(0).clamp_min(1e-2)
