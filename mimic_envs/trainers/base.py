"""The trainer plug-in interface and the on-disk layout of a training run.

A trainer turns an env id into a policy. Built-ins are ``sb3-ppo``, ``torchrl-ppo`` and
``dagger``; a third-party package adds one by declaring an entry point in the group
``mimic_envs.trainers`` that names a :class:`Trainer` subclass::

    [project.entry-points."mimic_envs.trainers"]
    my-sac = "my_package.trainer:MySACTrainer"

Run folder (``--out DIR``)::

    DIR/config.json        trainer, env id, seed, steps and the full trainer config
    DIR/tb/                TensorBoard scalars: charts/episode_reward, reward/<term>, err/<E_*>
    DIR/checkpoints/       intermediate checkpoints (trainer-specific format)
    DIR/policy/            the final policy: policy.json + the trainer's weight files

``policy.json`` names the trainer that wrote it, so :func:`mimic_envs.trainers.load_policy`
can ask that trainer to load it, whatever RL library it used.
"""

from __future__ import annotations

import dataclasses
import json
import tomllib
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Protocol

import numpy as np

from mimic_envs.ground.files import write_json_atomic

POLICY_FILE = "policy.json"

__all__ = [
    "POLICY_FILE",
    "Policy",
    "TrainResult",
    "Trainer",
    "apply_overrides",
    "policy_folder",
    "read_config_file",
    "read_policy_info",
    "write_json_atomic",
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

    @property
    def steps_per_second(self) -> float:
        return self.env_steps / max(self.seconds, 1e-9)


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
    ) -> TrainResult:
        """Train on ``env_id`` and write the run folder (see the module docstring).

        Args:
            env_id: a registered Mimic id (``MimicGo2-Trot-v0``) or ``module:id``.
            config: this trainer's config (:meth:`make_config`).
            out_dir: the run folder.
            seed: seeds the networks and the envs (robot i of the batched env: ``seed + i``).
            steps: env steps (default ``config.total_steps``).
            env_kwargs: keyword arguments of ``gym.make`` / ``gym.make_vec`` (a reward
                override, a reference file, ``randomize``, ``group__field`` overrides); they
                win per key over the config's ``env_kwargs`` field where it has one.
            progress: show a progress bar.
        """

    @abstractmethod
    def load_policy(self, policy_dir: Path) -> Policy:
        """Load a policy this trainer wrote into ``policy_dir`` (the folder of its
        ``policy.json``; :func:`policy_folder` finds it from a run folder)."""


def apply_overrides(cfg: Any, overrides: dict[str, Any], where: str = "config") -> Any:
    """Return a copy of dataclass ``cfg`` with ``overrides`` (nested dicts allowed) applied.

    A config class may name its retired keys in a ``renamed_keys`` class attribute (old ->
    new); such a key is refused with the new name, never mapped silently.

    Raises:
        ValueError: an override names a field that does not exist (the message lists them, or
            names the key that replaced a retired one).
    """
    names = {f.name: f for f in dataclasses.fields(cfg)}
    renamed = getattr(type(cfg), "renamed_keys", {})
    changes: dict[str, Any] = {}
    for key, value in overrides.items():
        if key not in names and key in renamed:
            raise ValueError(f"{where} key {key!r} was renamed: use {renamed[key]}")
        if key not in names:
            raise ValueError(f"unknown {where} key {key!r}; valid keys: {', '.join(sorted(names))}")
        current = getattr(cfg, key)
        if dataclasses.is_dataclass(current) and isinstance(value, dict):
            changes[key] = apply_overrides(current, value, where=f"{where}.{key}")
        else:
            changes[key] = tuple(value) if isinstance(current, tuple) else value
    return dataclasses.replace(cfg, **changes)


def read_config_file(path: str | Path) -> dict[str, Any]:
    """Read trainer overrides from a ``.json`` or ``.toml`` file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"config file not found: {path}")
    text = path.read_text()
    if path.suffix == ".toml":
        return tomllib.loads(text)
    if path.suffix == ".json":
        return json.loads(text)
    raise ValueError(f"config file {path} must end in .json or .toml")


def write_run_config(
    out_dir: Path, trainer: str, env_id: str, seed: int, steps: int, config: Any, **extra: Any
) -> None:
    """Write ``out_dir/config.json`` describing the run."""
    payload = {
        "trainer": trainer,
        "env_id": env_id,
        "seed": seed,
        "steps": steps,
        "config": dataclasses.asdict(config) if dataclasses.is_dataclass(config) else config,
        **extra,
    }
    write_json_atomic(out_dir / "config.json", payload)


def write_policy_info(
    policy_dir: Path, trainer: str, env_id: str, obs_mode: str, **extra: Any
) -> None:
    """Write ``policy.json``, which tells :func:`load_policy` which trainer reads the folder."""
    write_json_atomic(
        policy_dir / POLICY_FILE,
        {"trainer": trainer, "env_id": env_id, "obs_mode": obs_mode, **extra},
    )


def policy_folder(path: str | Path) -> Path:
    """The policy folder of ``path``: ``path`` itself when it holds ``policy.json``, else its
    ``policy/`` subfolder (``path`` is then a run folder).

    Raises:
        FileNotFoundError: neither holds a ``policy.json`` (the message says what to pass).
    """
    p = Path(path)
    if (p / POLICY_FILE).is_file():
        return p
    if (p / "policy" / POLICY_FILE).is_file():
        return p / "policy"
    if not p.exists():
        raise FileNotFoundError(
            f"policy folder not found: {path}; pass the --out folder of `mimic train` (or "
            "`mimic distill`) or its policy/ subfolder"
        )
    raise FileNotFoundError(
        f"no {POLICY_FILE} in {path}; pass the --out folder of `mimic train` or its policy/ "
        "subfolder"
    )


def read_policy_info(policy_dir: str | Path) -> dict[str, Any]:
    """Read ``policy.json`` of a policy folder (or of ``RUN/policy`` given the run folder)."""
    return json.loads((policy_folder(policy_dir) / POLICY_FILE).read_text())
