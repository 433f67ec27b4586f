"""``dagger``: distil a privileged teacher into a deployable student (paper's DAgger stage).

:class:`DAggerTrainer` documents the algorithm; :meth:`DAggerTrainer.train` reads top to
bottom like a CleanRL script. Plain numpy and torch: the teacher may come from any trainer.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch

from mimic_envs.trainers.base import (
    RUN_ENTRIES,
    Policy,
    Trainer,
    TrainResult,
    device_problem,
    policy_folder,
    read_policy_info,
)
from mimic_envs.trainers.config_overrides import check_finite
from mimic_envs.trainers.networks import build_mlp
from mimic_envs.trainers.obs_modes import refuse_other_obs_mode
from mimic_envs.trainers.rollout_stats import RolloutStats
from mimic_envs.trainers.run_folder import RunFolder, TrainingInterrupted, env_make_id
from mimic_envs.trainers.torch_policy import (
    TorchMLPPolicy,
    check_update,
    keep_torch_settings,
    load_torch_policy,
    policy_weights,
    save_torch_policy,
)

WEIGHTS_FILE = "student.pt"


@dataclass(frozen=True)
class DAggerConfig:
    """Hyperparameters of the ``dagger`` trainer (defaults sized for a 2-core CPU); the names
    it shares with the PPO trainers mean the same."""

    renamed_keys: ClassVar[dict[str, str]] = {"n_envs": "num_envs", "batch_size": "minibatch_size"}

    teacher: str = ""
    """Teacher policy folder (its ``policy.json``; any trainer, ``obs_mode`` "teacher").
    Required: ``mimic train ENV --trainer dagger --teacher DIR``."""
    total_steps: int = 500_000
    """Environment steps to train for (``--steps`` overrides)."""
    num_envs: int = 64
    """Robots rolled out together; teacher and student act on them as one batch. Measured on
    the 2-core development machine (nothing else running, ``MimicGo2-Trot-v0``, 16k-step runs
    at the same 4096 env steps per iteration, two alternating runs each): 8 robots x 512
    steps (the previous default) -> 1688 / 2137 env steps/s, 32 x 128 -> 2575 / 2988,
    64 x 64 -> 2907 / 3698."""
    vec_env: str = "batched"
    """``"batched"``: one :class:`~mimic_envs.envs.MimicVecEnv` (``gym.make_vec``, physics on
    every core); ``"serial"``: the old path, ``num_envs`` ``gym.make`` envs stepped in turn."""
    num_threads: int | None = None
    """Physics threads of the batched env (None: every usable core)."""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments of ``gym.make`` / ``gym.make_vec``; they override the teacher's
    recorded ones, and the ``env_kwargs`` argument of ``train()`` wins over both."""
    rollout_steps: int = 64
    """Steps per env per DAgger iteration (``num_envs * rollout_steps`` env steps each)."""
    beta_decay_iterations: int = 10
    """beta, the probability that an env step executes the teacher's action, falls linearly
    from 1 at iteration 0 to 0 at this iteration and stays 0 (0: the student acts from the
    start)."""
    dataset_size: int = 100_000
    """Most (student obs, teacher action) pairs kept; the oldest go first (~0.9 GB on Go2)."""
    bc_epochs: int = 2
    """Behaviour-cloning passes over the aggregated dataset after each rollout (its cost grows
    with the dataset: at 100k rows, 2 passes take about as long as a 4k-step rollout)."""
    minibatch_size: int = 512
    """Minibatch size of behaviour cloning."""
    learning_rate: float = 5e-4
    """Adam step size."""
    hidden_sizes: tuple[int, ...] = (256, 256, 128)
    """Hidden layers of the student MLP, ELU."""
    normalize_obs: bool = True
    """Standardize the student input with the mean/std of the aggregated data (saved)."""
    obs_clip: float = 10.0
    """Normalized observations are clipped to +-this."""
    time_budget_s: float | None = None
    """Stop after this much wall-clock training time, s (None: train for all the steps)."""
    checkpoint_every: int = 100_000
    """Save the student to ``checkpoints/`` every this many env steps (0: only the final)."""
    torch_threads: int = 2
    """Torch intra-op threads (rollouts and cloning take turns, so both cores)."""
    device: str = "cpu"
    """Torch device of the student."""

    def __post_init__(self) -> None:
        check_finite(self, type(self).__name__)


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


class DAggerTrainer(Trainer):
    """DAgger (Ross et al. 2011) from a privileged teacher to a deployable student.

    The paper's second stage: the PPO teacher sees the privileged ``"teacher"`` observation;
    the student sees only what the robot can measure (``obs_mode="student"``: projected
    gravity instead of orientation quaternions, no privileged block, and a 50-step
    proprioceptive history, which the env already stacks). Each iteration:

    1. Roll out ``num_envs`` envs in ``obs_mode="dict"`` for ``rollout_steps`` steps. At every
       step the teacher labels its observation with ``a_hat = teacher.act(obs["teacher"])``
       and the student proposes ``a = student(obs["student"])``; each env executes ``a_hat``
       with probability beta, else ``a``. beta falls from 1 (iteration 0 is plain behaviour
       cloning of teacher rollouts) to 0 (the student's own state distribution).
    2. Aggregate every ``(obs["student"], a_hat)`` into the dataset (FIFO, ``dataset_size``).
    3. Refit the input normalizer on the dataset and train the student (warm-started) by
       behaviour cloning, ``bc_epochs`` passes of ``mean ||a - a_hat||^2``.

    The student has no critic: the paper's student stage keeps a critic on the privileged
    state (``s_priv``), but DAgger is pure behaviour cloning of the teacher's labels, so there
    is no return to estimate and no value function to learn.

    TensorBoard (``out/tb``): ``charts/episode_reward``, ``reward/<term>``, ``err/<E_*>`` (the
    per-step norms / mean absolute errors of ``info["tracking_errors"]``, not ``mimic eval``'s
    mean squared errors) of the executed rollouts, ``losses/bc`` (mean over the iteration's
    minibatches), ``losses/rollout_mse`` (the student's own error on the states it visited,
    before the update), ``charts/beta`` and ``charts/dataset_size``. The student is saved to
    ``out/policy`` with ``obs_mode="student"``; ``load_policy`` gives ``.act(student_obs)``.

    An iteration whose cloning leaves a non-finite loss or weight stops the run with one line
    (:class:`~mimic_envs.trainers.torch_policy.TrainingDiverged`) before anything of it is
    saved.

    Env kwargs: when ``env_id`` is the teacher's, the teacher's recorded ``env_kwargs`` (its
    reference file, randomization) are the defaults, and the caller's override them.
    """

    name = "dagger"
    config_class = DAggerConfig

    @keep_torch_settings()  # the caller's torch threads, back after the run
    def train(
        self,
        env_id: str,
        config: DAggerConfig | None,
        out_dir: Path,
        *,
        seed: int = 0,
        steps: int | None = None,
        env_kwargs: dict[str, Any] | None = None,
        progress: bool = True,
        overwrite: bool = False,
    ) -> TrainResult:
        if config is None:
            config = self.make_config(env_id)
        teacher, teacher_info = _load_teacher(config.teacher)
        if overwrite:
            _check_teacher_outside(config.teacher, out_dir)
        if config.vec_env not in ("batched", "serial"):
            raise ValueError(f"vec_env must be 'batched' or 'serial', got {config.vec_env!r}")
        problem = device_problem(config.device)
        if problem:
            raise ValueError(f"device {config.device!r}: {problem}")
        # recorded resolved, so that the run's config.json reruns it from any folder
        config = dataclasses.replace(config, teacher=str(Path(config.teacher).resolve()))

        # ---- run folder, seeding; env kwargs: the teacher's, the config's, the caller's -----
        inherited = dict(teacher_info.get("env_kwargs") or {})
        for key in ("obs_mode", "observation__mode"):  # the teacher's mode, not the student's
            inherited.pop(key, None)
        if teacher_info["env_id"].split(":")[-1] != env_id.split(":")[-1]:
            warnings.warn(
                f"the teacher was trained on {teacher_info['env_id']}, not {env_id}; its "
                "actions may be poor labels here",
                stacklevel=2,
            )
            inherited = {}
        given = {**config.env_kwargs, **(env_kwargs or {})}
        owner = "dagger, which trains an obs_mode 'student' policy on obs_mode 'dict' rollouts"
        refuse_other_obs_mode(given, ("student", "dict"), owner, "drop it")
        env_kwargs = {**inherited, **given, "obs_mode": "dict"}
        config = dataclasses.replace(config, env_kwargs={})  # merged into env_kwargs above
        run = RunFolder(self.name, env_id, out_dir, config, seed=seed, steps=steps,
                        env_kwargs=env_kwargs, progress=progress, overwrite=overwrite)  # fmt: skip
        config = run.config
        per_iter = config.num_envs * config.rollout_steps
        n_iters = max(1, math.ceil(run.total / per_iter))
        run.prepare()  # refuses a used folder; the folder changes only at run.open()
        rng = np.random.default_rng(seed)
        torch.set_num_threads(config.torch_threads)
        device = torch.device(config.device)

        # ---- environments (in-process; teacher and student act on all of them at once) -----
        make_id = env_make_id(env_id)
        if config.vec_env == "batched":
            envs: Any = gym.make_vec(
                make_id,
                num_envs=config.num_envs,
                num_threads=config.num_threads,
                vectorization_mode="vector_entry_point",
                **env_kwargs,
            )
        else:
            envs = _SerialEnvs([gym.make(make_id, **env_kwargs) for _ in range(config.num_envs)])
        obs, _ = envs.reset(seed=seed)
        act_dim = envs.single_action_space.shape[0]
        obs_dim = obs["student"].shape[1]
        labels = np.asarray(teacher.act(obs["teacher"]), np.float32)
        if labels.size != config.num_envs * act_dim:
            envs.close()
            raise ValueError(
                f"teacher {config.teacher} returned {labels.size // config.num_envs} action "
                f"values per observation but {env_id} expects {act_dim}; was it trained for "
                "another robot?"
            )

        # ---- student, optimizer, aggregated dataset ---------------------------------------
        student = build_mlp(obs_dim, config.hidden_sizes, act_dim).to(device)
        with torch.no_grad():  # near-zero initial actions: start around the default pose
            student[-1].weight.mul_(0.01)
            student[-1].bias.zero_()
        optim = torch.optim.Adam(student.parameters(), lr=config.learning_rate)
        dataset = AggregatedDataset(min(config.dataset_size, n_iters * per_iter), obs_dim, act_dim)
        obs_mean = torch.zeros(obs_dim, device=device)
        obs_std = torch.ones(obs_dim, device=device)

        def normalize(x: torch.Tensor) -> torch.Tensor:
            return ((x - obs_mean) / obs_std).clamp(-config.obs_clip, config.obs_clip)

        def weights() -> dict[str, Any]:
            return policy_weights(
                student,
                head="clip",
                obs_loc=obs_mean,
                obs_scale=obs_std,
                obs_clip=config.obs_clip,
                hidden_sizes=config.hidden_sizes,
            )

        @run.policy_writer  # each policy folder written whole
        def save_policy(folder: Path, saved: dict[str, Any] | None = None,
                        env_steps: int | None = None) -> None:  # fmt: skip
            """A policy folder: ``saved`` (default the current student's :func:`weights`) and
            policy.json (obs_mode "student")."""
            save_torch_policy(folder, WEIGHTS_FILE, saved or weights(), trainer=self.name,
                              env_id=env_id, obs_mode="student",
                              env_kwargs={**env_kwargs, "obs_mode": "student"},
                              reference=run.reference,
                              env_steps=run.env_steps if env_steps is None else env_steps,
                              teacher=str(config.teacher),
                              config=dataclasses.asdict(config))  # fmt: skip

        stats = RolloutStats()
        run.open(bar_total=n_iters * per_iter)  # envs and networks built: the run has started
        stopped: TrainingInterrupted | None = None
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
                    labels = np.asarray(labels, np.float32).reshape(config.num_envs, act_dim)
                    with torch.no_grad():
                        own = student(normalize(torch.as_tensor(student_obs, device=device)))
                        own = own.clamp(-1.0, 1.0).cpu().numpy()
                    sq_err += float(np.square(own - labels).sum())
                    use_teacher = rng.random(config.num_envs) < beta
                    actions = np.where(use_teacher[:, None], labels, own)
                    dataset.add(student_obs, labels)
                    obs, rewards, term, trunc, info = envs.step(actions)
                    stats.add_batch(info, rewards, term | trunc)
                    run.advance(config.num_envs)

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
                    for start in range(0, dataset.size, config.minibatch_size):
                        idx = perm[start : start + config.minibatch_size]
                        x = normalize(x_all[idx].to(device))
                        y = y_all[idx].to(device)
                        loss = (student(x) - y).square().sum(-1).mean()  # ||a - a_hat||^2
                        optim.zero_grad()
                        loss.backward()
                        optim.step()
                        loss_sum += float(loss.detach())
                        n_batches += 1
                # a diverged update stops the run before anything of it is saved
                check_update(self.name, it + 1, run.env_steps,
                             {"bc_loss": loss_sum / max(n_batches, 1)}, [("student", student)],
                             hint="lower learning_rate")  # fmt: skip
                run.update_done(copy.deepcopy(weights()))  # what a Ctrl-C saves

                # logging, checkpoints, time budget
                scalars = stats.flush()
                scalars["losses/bc"] = loss_sum / max(n_batches, 1)
                scalars["losses/rollout_mse"] = sq_err / per_iter
                scalars["charts/beta"] = beta
                scalars["charts/dataset_size"] = float(dataset.size)
                run.log(scalars, bc=f"{scalars['losses/bc']:.4f}", beta=f"{beta:.2f}")
                if run.checkpoint_due():
                    save_policy(run.checkpoint_folder())
                if run.out_of_time():
                    break
        except KeyboardInterrupt:
            stopped = run.interrupted(save_policy)  # the last finished iteration, saved
        except BaseException:
            run.failed()  # no checkpoint yet: the earlier run is back
            raise
        finally:
            run.close()
            envs.close()
        if stopped is not None:
            raise stopped

        # ---- final checkpoint and policy: the student, obs_mode "student" ------------------
        save_policy(run.checkpoint_folder())
        save_policy(run.policy_dir)
        return run.finish()

    def load_policy(self, policy_dir: Path) -> TorchMLPPolicy:
        return load_torch_policy(policy_dir)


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


def _check_teacher_outside(teacher: str, out_dir: str | Path) -> None:
    """Refuse an ``overwrite`` that would delete the teacher (a teacher inside the run folder
    being replaced)."""
    folder = policy_folder(teacher).resolve()
    out = Path(out_dir).resolve()
    if any(folder.is_relative_to(out / name) for name in RUN_ENTRIES):
        raise ValueError(
            f"the teacher {teacher} lies inside the run folder {out_dir} that --overwrite "
            "(overwrite=True) would clear; choose another --out"
        )
