"""The trainer plug-in interface and the on-disk layout of a training run.

A trainer turns an env id into a policy. Built-ins are ``sb3-ppo``, ``torchrl-ppo`` and
``dagger``; a third-party package adds one by declaring an entry point in the group
``mimic_envs.trainers`` that names a :class:`Trainer` subclass::

    [project.entry-points."mimic_envs.trainers"]
    my-sac = "my_package.trainer:MySACTrainer"

Run folder (``--out DIR``)::

    DIR/config.json        trainer, env id, seed, steps and the full trainer config
    DIR/tb/                TensorBoard scalars: charts/episode_reward, reward/<term>, err/<E_*>;
                           the same in tb/progress.csv (time/total_timesteps = env steps)
    DIR/checkpoints/step_<N>/  the policy after N env steps, a policy folder like policy/
    DIR/policy/            the final policy: policy.json + the trainer's weight files

``policy.json`` names the trainer that wrote it, so :func:`mimic_envs.trainers.load_policy`
can ask that trainer to load it, whatever RL library it used. The PPO trainers also write
``train_state.pt`` into each of their policy folders (critic, optimizer, normalizer and
step-size state: :data:`~mimic_envs.trainers.resume.TRAIN_STATE_FILE`), from which
``train(..., resume=DIR)`` continues the run (:mod:`mimic_envs.trainers.resume`).

A run folder is never trained into twice by accident: ``train(..., overwrite=False)`` refuses
an ``out_dir`` that already holds a run (:func:`prepare_run_folder`), and only a folder whose
``config.json`` is a run's (it names its trainer and config) is ever replaced. With
``overwrite`` the earlier run is moved aside to ``DIR/.replaced-<UTC>/`` once the new one has
started (its envs and networks built), moved back if the new run fails before its first
checkpoint or is stopped (Ctrl-C, SIGTERM) before its first update, kept aside with a line
naming how to restore it if the new run is stopped later, and deleted once the new run writes
a scheduled checkpoint or finishes (:func:`move_run_aside`); a ``.replaced-*`` folder left by
a killed run is named, with how to restore it, by the next run into the folder. Ctrl-C
saves the last finished update to ``checkpoints/step_<N>/`` and ``policy/`` and raises
:class:`~mimic_envs.trainers.run_folder.TrainingInterrupted`. Every policy folder is written
into a temporary sibling and swapped in whole (:func:`write_policy_folder`), so a reader never
sees a half-written or mixed one.

The helpers around the run folder live in modules of their own, one job each, and are
re-exported here (``from mimic_envs.trainers.base import ...`` keeps working):
:mod:`~mimic_envs.trainers.config_overrides` (``--set`` overrides, config files),
:mod:`~mimic_envs.trainers.policy_records` (``policy.json``, finding a policy folder),
:mod:`~mimic_envs.trainers.policy_folder_writer` (a policy folder written whole),
:mod:`~mimic_envs.trainers.run_entries` (what a run writes, its ``config.json``),
:mod:`~mimic_envs.trainers.run_folder_checks` (whether a folder may take a new run),
:mod:`~mimic_envs.trainers.replaced_run` (the earlier run an ``overwrite`` moves aside) and
:mod:`~mimic_envs.trainers.torch_device` (whether torch can use a device).
"""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

import numpy as np

from mimic_envs.ground.files import write_json_atomic
from mimic_envs.trainers.config_overrides import (
    NON_NEGATIVE_KEYS,
    POSITIVE_KEYS,
    UNIT_INTERVAL_KEYS,
    apply_overrides,
    read_config_file,
)
from mimic_envs.trainers.policy_folder_writer import write_policy_folder
from mimic_envs.trainers.policy_records import (
    POLICY_FILE,
    check_observation_version,
    corrupt_file_error,
    latest_checkpoint,
    policy_folder,
    read_policy_info,
    write_policy_info,
)
from mimic_envs.trainers.replaced_run import (
    REPLACED_PREFIX,
    move_run_aside,
    replaced_note,
    replaced_runs,
    restore_replaced_run,
)
from mimic_envs.trainers.run_entries import RUN_ENTRIES, is_run_config, write_run_config
from mimic_envs.trainers.run_folder_checks import check_run_folder, prepare_run_folder
from mimic_envs.trainers.torch_device import device_problem

if TYPE_CHECKING:
    from mimic_envs.trainers.resume import ResumePoint

__all__ = [
    "NON_NEGATIVE_KEYS",
    "POLICY_FILE",
    "POSITIVE_KEYS",
    "REPLACED_PREFIX",
    "RUN_ENTRIES",
    "UNIT_INTERVAL_KEYS",
    "Policy",
    "TrainResult",
    "Trainer",
    "apply_overrides",
    "check_observation_version",
    "check_run_folder",
    "corrupt_file_error",
    "device_problem",
    "is_run_config",
    "latest_checkpoint",
    "move_run_aside",
    "policy_folder",
    "prepare_run_folder",
    "read_config_file",
    "read_policy_info",
    "replaced_note",
    "replaced_runs",
    "restore_replaced_run",
    "write_json_atomic",
    "write_policy_folder",
    "write_policy_info",
    "write_run_config",
]


class Policy(Protocol):
    """A trained policy: deterministic actions for observations of its env's ``obs_mode``."""

    env_id: str
    obs_mode: str

    def act(self, obs: Any) -> np.ndarray:
        """Action for one observation (or a batch with a leading axis)."""
        ...


@dataclass
class TrainResult:
    """What a finished training run produced."""

    out_dir: Path
    policy_dir: Path
    env_steps: int
    seconds: float
    metrics: dict[str, float] = field(default_factory=dict)
    """Final figures, e.g. ``charts/episode_reward`` and ``perf/steps_per_sec``."""
    resumed_from: int = 0
    """The env steps trained before this run resumed (0: a new run); ``env_steps`` and
    ``seconds`` are then the total and this run's time."""

    @property
    def steps_per_second(self) -> float:
        return (self.env_steps - self.resumed_from) / max(self.seconds, 1e-9)


class Trainer(ABC):
    """Base class of trainer plug-ins.

    Subclasses set :attr:`name` and :attr:`config_class` (a dataclass of hyperparameters with
    documented defaults) and implement :meth:`train` and :meth:`load_policy`.
    """

    name: ClassVar[str] = ""
    config_class: ClassVar[type] = object

    def default_config(self, env_id: str) -> Any:
        """Per-robot defaults for ``env_id`` (override to tune by robot)."""
        return self.config_class()

    def make_config(self, env_id: str, overrides: dict[str, Any] | None = None) -> Any:
        """Defaults for ``env_id`` with ``overrides`` applied; unknown keys are an error."""
        cfg = self.default_config(env_id)
        return apply_overrides(cfg, overrides or {}, where=f"trainer {self.name!r} config")

    @abstractmethod
    def train(
        self,
        env_id: str,
        config: Any,
        out_dir: Path,
        *,
        seed: int = 0,
        steps: int | None = None,
        env_kwargs: dict[str, Any] | None = None,
        progress: bool = True,
        overwrite: bool = False,
        resume: str | Path | None = None,
    ) -> TrainResult:
        """Train on ``env_id`` and write the run folder (see the module docstring).

        From Python the envs are nominal unless ``env_kwargs`` says otherwise: no domain
        randomization (``randomize`` is False by default), whereas ``mimic train`` and
        ``mimic distill`` turn it on unless ``--no-randomize`` is given. Pass
        ``env_kwargs={"randomize": True}`` to train what the CLI trains. The built-in trainers
        seed Python's ``random``, numpy's global generator and torch for the run and restore
        the caller's generator states when it returns (or fails).

        Args:
            env_id: a registered Mimic id (``MimicGo2-Trot-v0``) or ``module:id``.
            config: this trainer's config (:meth:`make_config`).
            out_dir: the run folder.
            seed: seeds the networks and the envs (robot i of the batched env: ``seed + i``).
            steps: env steps (default ``config.total_steps``).
            env_kwargs: keyword arguments of ``gym.make`` / ``gym.make_vec`` (a reward
                override, a reference file, ``randomize``, ``group__field`` overrides); they
                win per key over the config's ``env_kwargs`` field where it has one. The
                observation mode is the trainer's (the PPO config's ``obs_mode``): one asked
                for here that contradicts it is refused (:mod:`~mimic_envs.trainers.obs_modes`).
            progress: show a progress bar.
            overwrite: train into an ``out_dir`` that holds an earlier run, deleting its
                ``policy/``, ``checkpoints/``, ``tb/`` and ``config.json`` once the new run
                has started (envs and networks built; a failed start leaves them); without
                it such a folder is refused (:func:`prepare_run_folder`).
            resume: a run folder of this trainer (``out_dir`` itself) to continue from its
                latest checkpoint (:func:`resume_point`) up to ``steps`` env steps in all,
                with the config, seed and env arguments its ``config.json`` records
                (``config`` may then be None, and ``seed`` / ``env_kwargs`` are not used).
                Optional: a plug-in without it cannot resume (``mimic train --resume``
                says so).

        Raises:
            FileExistsError: ``out_dir`` holds an earlier run and ``overwrite`` is False.
            ValueError: ``env_kwargs`` ask for another observation mode than the trainer's.
            ValueError, FileNotFoundError: ``resume`` is not a run this trainer can continue
                to ``steps`` (:func:`resume_point`).
            TrainingInterrupted: Ctrl-C (a :class:`KeyboardInterrupt`); the last finished
                update was saved (:class:`~mimic_envs.trainers.run_folder.TrainingInterrupted`).
        """

    def resume_config(self, env_id: str, point: ResumePoint, given: Any = None) -> Any:
        """The config ``point``'s run recorded (:meth:`make_config` of it).

        Raises:
            ValueError: ``given`` (a config passed to ``train`` beside ``resume``; None: not
                checked) differs from it in another field than ``total_steps``.
        """
        config = self.make_config(env_id, point.config)
        if given is not None and dataclasses.is_dataclass(given):
            recorded, passed = dataclasses.asdict(config), dataclasses.asdict(given)
            differ = sorted(
                k for k in passed if k != "total_steps" and passed[k] != recorded.get(k)
            )
            if differ:
                raise ValueError(
                    f"{point.run_dir} was trained with another {', '.join(differ)}; a resumed "
                    "run keeps its recorded config: pass config=None"
                )
        return config

    @abstractmethod
    def load_policy(self, policy_dir: Path) -> Policy:
        """Load a policy this trainer wrote into ``policy_dir`` (the folder of its
        ``policy.json``; :func:`policy_folder` finds it from a run folder)."""
