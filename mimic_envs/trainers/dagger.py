"""``dagger``: distil a privileged teacher into a deployable student (paper's DAgger stage).

:class:`DAggerTrainer` documents the algorithm; :meth:`DAggerTrainer.train` reads top to
bottom like a CleanRL script. Plain numpy and torch: the teacher may come from any trainer.
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from mimic_envs.trainers.base import (
    Policy,
    Trainer,
    TrainResult,
    read_policy_info,
    write_policy_info,
    write_run_config,
)
from mimic_envs.trainers.networks import build_mlp
from mimic_envs.trainers.rollout_stats import RolloutStats, make_progress, progress_postfix

WEIGHTS_FILE = "student.pt"


@dataclass(frozen=True)
class DAggerConfig:
    """Hyperparameters of the ``dagger`` trainer (defaults sized for a 2-core CPU)."""

    teacher: str = ""
    """Teacher policy folder (its ``policy.json``; any trainer, ``obs_mode`` "teacher").
    Required: ``mimic train ENV --trainer dagger --teacher DIR``."""
    total_steps: int = 500_000
    """Environment steps to train for (``--steps`` overrides)."""
    n_envs: int = 8
    """Robots rolled out together; teacher and student act on them as one batch."""
    vec_env: str = "batched"
    """``"batched"``: one :class:`~mimic_envs.envs.MimicVecEnv` (``gym.make_vec``, physics on
    every core); ``"serial"``: the old path, ``n_envs`` ``gym.make`` envs stepped in turn."""
    num_threads: int | None = None
    """Physics threads of the batched env (None: every usable core)."""
    rollout_steps: int = 512
    """Steps per env per DAgger iteration (``n_envs * rollout_steps`` env steps each)."""
    beta_decay_iterations: int = 10
    """beta, the probability that an env step executes the teacher's action, falls linearly
    from 1 at iteration 0 to 0 at this iteration and stays 0 (0: the student acts from the
    start)."""
    dataset_size: int = 100_000
    """Most (student obs, teacher action) pairs kept; the oldest go first (~0.9 GB on Go2)."""
    bc_epochs: int = 2
    """Behaviour-cloning passes over the aggregated dataset after each rollout (its cost grows
    with the dataset: at 100k rows, 2 passes take about as long as a 4k-step rollout)."""
    batch_size: int = 512
    """Minibatch size of behaviour cloning."""
    learning_rate: float = 5e-4
    """Adam step size."""
    hidden_sizes: tuple[int, ...] = (256, 256, 128)
    """Hidden layers of the student MLP, ELU."""
    normalize_obs: bool = True
    """Standardize the student input with the mean/std of the aggregated data (saved)."""
    obs_clip: float = 10.0
    """Normalized observations are clipped to +-this."""
    checkpoint_every: int = 100_000
    """Save the student every this many env steps (0: only the final policy)."""
    torch_threads: int = 2
    """Torch intra-op threads (rollouts and cloning take turns, so both cores)."""
    device: str = "cpu"
    """Torch device of the student."""


class AggregatedDataset:
    """DAgger's dataset: a ring buffer of (student obs, teacher action) with running moments.

    The sums of x and x^2 (float64) follow every insert and eviction, so fitting the
    normalizer costs O(obs_dim), not a pass over up to a gigabyte of observations.
    """

    def __init__(self, capacity: int, obs_dim: int, act_dim: int) -> None:
        self.obs = np.empty((capacity, obs_dim), dtype=np.float32)
        self.act = np.empty((capacity, act_dim), dtype=np.float32)
        self.size = 0
        self._next = 0
        self._sum = np.zeros(obs_dim)
        self._sumsq = np.zeros(obs_dim)

    def add(self, obs: np.ndarray, act: np.ndarray) -> None:
        """Append a batch of rows, overwriting the oldest once full."""
        cap = len(self.obs)
        idx = (self._next + np.arange(len(obs))) % cap
        old = idx[idx < self.size]  # rows about to be evicted
        if len(old):
            self._sum -= self.obs[old].sum(0, dtype=np.float64)
            self._sumsq -= np.square(self.obs[old], dtype=np.float64).sum(0)
        self.obs[idx], self.act[idx] = obs, act
        self._sum += obs.sum(0, dtype=np.float64)
        self._sumsq += np.square(obs, dtype=np.float64).sum(0)
        self._next = int(idx[-1] + 1) % cap
        self.size = min(cap, self.size + len(obs))

    def mean_std(self, floor: float = 1e-2) -> tuple[np.ndarray, np.ndarray]:
        """Per-channel mean and standard deviation (at least ``floor``) of the stored rows."""
        mean = self._sum / self.size
        var = np.maximum(self._sumsq / self.size - mean**2, 0.0)
        return mean.astype(np.float32), np.maximum(np.sqrt(var), floor).astype(np.float32)


class DAggerPolicy:
    """A DAgger student: normalize, MLP, clip to [-1, 1]; acts on ``obs_mode="student"`` obs."""

    def __init__(self, policy_dir: Path, info: dict[str, Any]) -> None:
        self.env_id: str = info["env_id"]
        self.obs_mode: str = info["obs_mode"]
        w = torch.load(policy_dir / WEIGHTS_FILE, map_location="cpu", weights_only=True)
        self.net = build_mlp(int(w["obs_dim"]), tuple(w["hidden_sizes"]), int(w["act_dim"]))
        self.net.load_state_dict(w["state_dict"])
        self.net.eval()
        self._mean, self._std, self._clip = w["obs_mean"], w["obs_std"], float(w["obs_clip"])

    @torch.no_grad()
    def act(self, obs: Any) -> np.ndarray:
        """Action for one student observation or a batch with a leading axis."""
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32))
        x = ((x - self._mean) / self._std).clamp(-self._clip, self._clip)
        return self.net(x).clamp(-1.0, 1.0).numpy()


class DAggerTrainer(Trainer):
    """DAgger (Ross et al. 2011) from a privileged teacher to a deployable student.

    The paper's second stage: the PPO teacher sees the privileged ``"teacher"`` observation;
    the student sees only what the robot can measure (``obs_mode="student"``: projected
    gravity instead of orientation quaternions, no privileged block, and a 50-step
    proprioceptive history, which the env already stacks). Each iteration:

    1. Roll out ``n_envs`` envs in ``obs_mode="dict"`` for ``rollout_steps`` steps. At every
       step the teacher labels its observation with ``a_hat = teacher.act(obs["teacher"])``
       and the student proposes ``a = student(obs["student"])``; each env executes ``a_hat``
       with probability beta, else ``a``. beta falls from 1 (iteration 0 is plain behaviour
       cloning of teacher rollouts) to 0 (the student's own state distribution).
    2. Aggregate every ``(obs["student"], a_hat)`` into the dataset (FIFO, ``dataset_size``).
    3. Refit the input normalizer on the dataset and train the student (warm-started) by
       behaviour cloning, ``bc_epochs`` passes of ``mean ||a - a_hat||^2``.

    TensorBoard (``out/tb``): ``charts/episode_reward``, ``reward/<term>``, ``err/<E_*>`` of
    the executed rollouts, ``losses/bc`` (mean over the iteration's minibatches),
    ``losses/rollout_mse`` (the student's own error on the states it visited, before the
    update), ``charts/beta`` and ``charts/dataset_size``. The student is saved to
    ``out/policy`` with ``obs_mode="student"``; ``load_policy`` gives ``.act(student_obs)``.

    Env kwargs: when ``env_id`` is the teacher's, the teacher's recorded ``env_kwargs`` (its
    reference file, randomization) are the defaults, and the caller's override them.
    """

    name = "dagger"
    config_class = DAggerConfig

    def train(
        self,
        env_id: str,
        config: DAggerConfig,
        out_dir: Path,
        *,
        seed: int = 0,
        steps: int | None = None,
        env_kwargs: dict[str, Any] | None = None,
        progress: bool = True,
    ) -> TrainResult:
        from torch.utils.tensorboard import SummaryWriter

        teacher, teacher_info = _load_teacher(config.teacher)

        # ---- run folder, seeding ----------------------------------------------------------
        out_dir = Path(out_dir)
        total = int(steps if steps is not None else config.total_steps)
        config = dataclasses.replace(config, total_steps=total)
        if config.vec_env not in ("batched", "serial"):
            raise ValueError(f"vec_env must be 'batched' or 'serial', got {config.vec_env!r}")
        inherited = dict(teacher_info.get("env_kwargs") or {})
        inherited.pop("obs_mode", None)
        if teacher_info["env_id"].split(":")[-1] != env_id.split(":")[-1]:
            warnings.warn(
                f"the teacher was trained on {teacher_info['env_id']}, not {env_id}; its "
                "actions may be poor labels here",
                stacklevel=2,
            )
            inherited = {}
        env_kwargs = {**inherited, **(env_kwargs or {}), "obs_mode": "dict"}
        write_run_config(out_dir, self.name, env_id, seed, total, config, env_kwargs=env_kwargs)
        torch.manual_seed(seed)
        rng = np.random.default_rng(seed)
        torch.set_num_threads(config.torch_threads)
        device = torch.device(config.device)

        # ---- environments (in-process; teacher and student act on all of them at once) -----
        make_id = env_id if ":" in env_id else f"mimic_envs:{env_id}"
        if config.vec_env == "batched":
            envs: Any = gym.make_vec(
                make_id,
                num_envs=config.n_envs,
                num_threads=config.num_threads,
                vectorization_mode="vector_entry_point",
                **env_kwargs,
            )
        else:
            envs = _SerialEnvs([gym.make(make_id, **env_kwargs) for _ in range(config.n_envs)])
        obs, _ = envs.reset(seed=seed)
        act_dim = envs.single_action_space.shape[0]
        obs_dim = obs["student"].shape[1]
        labels = np.asarray(teacher.act(obs["teacher"]), np.float32)
        if labels.size != config.n_envs * act_dim:
            envs.close()
            raise ValueError(
                f"teacher {config.teacher} returned {labels.size // config.n_envs} action "
                f"values per observation but {env_id} expects {act_dim}; was it trained for "
                "another robot?"
            )

        # ---- student, optimizer, aggregated dataset ---------------------------------------
        student = build_mlp(obs_dim, config.hidden_sizes, act_dim).to(device)
        with torch.no_grad():  # near-zero initial actions: start around the default pose
            student[-1].weight.mul_(0.01)
            student[-1].bias.zero_()
        optim = torch.optim.Adam(student.parameters(), lr=config.learning_rate)
        per_iter = config.n_envs * config.rollout_steps
        n_iters = max(1, math.ceil(total / per_iter))
        dataset = AggregatedDataset(min(config.dataset_size, n_iters * per_iter), obs_dim, act_dim)
        obs_mean = torch.zeros(obs_dim, device=device)
        obs_std = torch.ones(obs_dim, device=device)

        def normalize(x: torch.Tensor) -> torch.Tensor:
            return ((x - obs_mean) / obs_std).clamp(-config.obs_clip, config.obs_clip)

        writer = SummaryWriter(str(out_dir / "tb"))
        stats = RolloutStats()
        bar = make_progress(n_iters * per_iter, f"dagger {env_id}", enabled=progress)
        ckpt_dir, next_ckpt = out_dir / "checkpoints", config.checkpoint_every or None
        last: dict[str, float] = {}
        env_steps = 0
        t0 = time.perf_counter()
        try:
            for it in range(n_iters):
                # ALGO LOGIC: roll out the beta-mixture, teacher labels every visited state
                if config.beta_decay_iterations > 0:
                    beta = max(0.0, 1.0 - it / config.beta_decay_iterations)
                else:
                    beta = 0.0
                student.eval()
                sq_err = 0.0
                for _ in range(config.rollout_steps):
                    student_obs = obs["student"]
                    labels = teacher.act(obs["teacher"])
                    labels = np.asarray(labels, np.float32).reshape(config.n_envs, act_dim)
                    with torch.no_grad():
                        own = student(normalize(torch.as_tensor(student_obs, device=device)))
                        own = own.clamp(-1.0, 1.0).cpu().numpy()
                    sq_err += float(np.square(own - labels).sum())
                    use_teacher = rng.random(config.n_envs) < beta
                    actions = np.where(use_teacher[:, None], labels, own)
                    dataset.add(student_obs, labels)
                    obs, rewards, term, trunc, info = envs.step(actions)
                    stats.add_batch(info, rewards, term | trunc)
                    env_steps += config.n_envs
                    bar.update(config.n_envs)

                # ALGO LOGIC: behaviour cloning on the aggregated dataset
                if config.normalize_obs:
                    mean, std = dataset.mean_std()
                    obs_mean = torch.as_tensor(mean, device=device)
                    obs_std = torch.as_tensor(std, device=device)
                x_all = torch.from_numpy(dataset.obs[: dataset.size])  # views, no copy
                y_all = torch.from_numpy(dataset.act[: dataset.size])
                student.train()
                loss_sum, n_batches = 0.0, 0
                for _ in range(config.bc_epochs):
                    perm = torch.randperm(dataset.size)
                    for start in range(0, dataset.size, config.batch_size):
                        idx = perm[start : start + config.batch_size]
                        x = normalize(x_all[idx].to(device))
                        y = y_all[idx].to(device)
                        loss = (student(x) - y).square().sum(-1).mean()  # ||a - a_hat||^2
                        optim.zero_grad()
                        loss.backward()
                        optim.step()
                        loss_sum += float(loss.detach())
                        n_batches += 1

                # logging
                scalars = stats.flush()
                scalars["losses/bc"] = loss_sum / max(n_batches, 1)
                scalars["losses/rollout_mse"] = sq_err / per_iter
                scalars["charts/beta"] = beta
                scalars["charts/dataset_size"] = float(dataset.size)
                scalars["perf/steps_per_sec"] = env_steps / (time.perf_counter() - t0)
                for key, value in scalars.items():
                    writer.add_scalar(key, value, env_steps)
                last.update(scalars)
                bar.set_postfix(**progress_postfix(last), bc=f"{scalars['losses/bc']:.4f}",
                                beta=f"{beta:.2f}")  # fmt: skip
                if next_ckpt and env_steps >= next_ckpt:
                    _save_student(
                        ckpt_dir / f"step_{env_steps}.pt", student, obs_mean, obs_std, config
                    )
                    next_ckpt += config.checkpoint_every
        finally:
            bar.close()
            writer.close()
            envs.close()
        seconds = time.perf_counter() - t0
        _save_student(ckpt_dir / f"step_{env_steps}.pt", student, obs_mean, obs_std, config)
        write_run_config(out_dir, self.name, env_id, seed, total, config, env_kwargs=env_kwargs,
                         trained_steps=env_steps, seconds=seconds)  # fmt: skip

        # ---- final policy: the student, obs_mode "student" ---------------------------------
        policy_dir = out_dir / "policy"
        _save_student(policy_dir / WEIGHTS_FILE, student, obs_mean, obs_std, config)
        write_policy_info(
            policy_dir,
            self.name,
            env_id,
            "student",
            env_kwargs={**env_kwargs, "obs_mode": "student"},
            teacher=str(config.teacher),
            architecture={
                "obs_dim": obs_dim,
                "act_dim": act_dim,
                "hidden_sizes": list(config.hidden_sizes),
                "activation": "elu",
                "head": "linear, clipped to [-1, 1]",
            },
            config=dataclasses.asdict(config),
        )
        metrics = {**last, "perf/steps_per_sec": env_steps / max(seconds, 1e-9)}
        return TrainResult(out_dir, policy_dir, env_steps, seconds, metrics)

    def load_policy(self, policy_dir: Path) -> DAggerPolicy:
        info = read_policy_info(policy_dir)
        return DAggerPolicy(Path(info["_dir"]), info)


class _SerialEnvs:
    """The old path: ``gym.make`` envs stepped in turn, with the batched env's interface
    (dict observations of shape (N, ...), SAME_STEP resets, info arrays of shape (N,))."""

    def __init__(self, envs: list[gym.Env]) -> None:
        self.envs = envs
        self.single_action_space = envs[0].action_space

    def reset(self, seed: int) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        obs = [env.reset(seed=seed + i)[0] for i, env in enumerate(self.envs)]
        return {k: np.stack([o[k] for o in obs]) for k in obs[0]}, {}

    def step(self, actions: np.ndarray) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, Any]:
        obs, rewards, terms, truncs, infos = [], [], [], [], []
        for env, a in zip(self.envs, actions, strict=True):
            o, r, term, trunc, info = env.step(a)
            obs.append(env.reset()[0] if term or trunc else o)
            rewards.append(r), terms.append(term), truncs.append(trunc), infos.append(info)
        batch = {
            key: {k: np.array([i[key][k] for i in infos]) for k in infos[0][key]}
            for key in ("reward_terms", "tracking_errors")
        }
        stacked = {k: np.stack([o[k] for o in obs]) for k in obs[0]}
        return stacked, np.array(rewards), np.array(terms), np.array(truncs), batch

    def close(self) -> None:
        for env in self.envs:
            env.close()


def _load_teacher(path: str) -> tuple[Policy, dict[str, Any]]:
    """The teacher policy and its ``policy.json``, with errors that say what to pass."""
    from mimic_envs.trainers import load_policy

    if not str(path).strip():
        raise ValueError(
            "dagger needs a teacher policy: pass --teacher DIR (the --out folder of a "
            "`mimic train --trainer sb3-ppo` run, or its policy/ subfolder), or set the "
            "config field 'teacher'"
        )
    if not Path(path).exists():
        raise FileNotFoundError(
            f"teacher policy folder {path} does not exist; pass the --out folder of a "
            "finished `mimic train` run (or its policy/ subfolder)"
        )
    info = read_policy_info(path)
    if info.get("obs_mode") != "teacher":
        raise ValueError(
            f"teacher {path} acts on obs_mode={info.get('obs_mode')!r} observations; DAgger "
            "needs a policy trained on the privileged obs_mode='teacher' (the default of "
            "sb3-ppo and torchrl-ppo)"
        )
    return load_policy(path), info


def _save_student(
    path: Path, net: nn.Module, mean: torch.Tensor, std: torch.Tensor, config: DAggerConfig
) -> None:
    first, last = net[0], net[-1]
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save(
        {
            "state_dict": {k: v.detach().cpu() for k, v in net.state_dict().items()},
            "obs_dim": first.in_features,
            "act_dim": last.out_features,
            "hidden_sizes": list(config.hidden_sizes),
            "obs_mean": mean.cpu(),
            "obs_std": std.cpu(),
            "obs_clip": config.obs_clip,
        },
        path,
    )
