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
started (its envs and networks built), moved back if the new run stops before its first
checkpoint (an error, Ctrl-C), and deleted once the new run has a checkpoint
(:func:`move_run_aside`); a ``.replaced-*`` folder left by a killed run is named, with how to
restore it, by the next run into the folder. Ctrl-C saves the last finished update to
``checkpoints/step_<N>/`` and ``policy/`` and raises
:class:`~mimic_envs.trainers.run_folder.TrainingInterrupted`. Every policy folder is written
into a temporary sibling and swapped in whole (:func:`write_policy_folder`), so a reader never
sees a half-written or mixed one.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import shlex
import shutil
import tempfile
import time
import tomllib
import types
import typing
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

import numpy as np

from mimic_envs.ground.files import write_json_atomic

if TYPE_CHECKING:
    from mimic_envs.trainers.resume import ResumePoint

POLICY_FILE = "policy.json"
RUN_ENTRIES = ("config.json", "policy", "checkpoints", "tb")
"""What a training run writes into its folder (:func:`move_run_aside` replaces them; inside
``checkpoints/`` only the ``step_<N>`` folders)."""
REPLACED_PREFIX = ".replaced-"
"""``DIR/.replaced-<UTC>/``: the earlier run an ``overwrite`` moved aside
(:func:`move_run_aside`)."""
POSITIVE_KEYS = frozenset({
    "total_steps", "num_envs", "num_steps", "minibatch_size", "update_epochs", "rollout_steps",
    "bc_epochs", "dataset_size", "num_workers", "num_threads", "torch_threads", "hidden_sizes",
    "learning_rate", "desired_kl", "max_grad_norm", "target_kl", "init_std", "obs_clip",
    "time_budget_s",
})  # fmt: skip
"""Config keys whose values (each entry, for a tuple) must be > 0 when set."""
NON_NEGATIVE_KEYS = frozenset({"checkpoint_every", "ent_coef", "vf_coef", "beta_decay_iterations"})
"""Config keys whose values must be >= 0 when set."""
UNIT_INTERVAL_KEYS = frozenset({"gamma", "gae_lambda"})
"""Config keys whose values must lie in [0, 1] (discount, GAE lambda)."""

__all__ = [
    "POLICY_FILE",
    "Policy",
    "TrainResult",
    "Trainer",
    "apply_overrides",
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


def apply_overrides(cfg: Any, overrides: dict[str, Any], where: str = "config") -> Any:
    """Return a copy of dataclass ``cfg`` with ``overrides`` (nested dicts allowed) applied.

    Each value is checked against its field's type (an int where a float is expected is
    converted; a list where a tuple is expected too), and the sizes, step sizes and budgets
    of :data:`POSITIVE_KEYS` / :data:`NON_NEGATIVE_KEYS` against their sign, so that a bad
    ``--set`` is one line before anything is written. A config class may name its retired
    keys in a ``renamed_keys`` class attribute (old -> new); such a key is refused with the
    new name, never mapped silently.

    Raises:
        ValueError: an override names a field that does not exist (the message lists them, or
            names the key that replaced a retired one), or has the wrong type or sign.
    """
    names = {f.name: f for f in dataclasses.fields(cfg)}
    hints = typing.get_type_hints(type(cfg))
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
            continue
        checked = _checked_value(value, hints.get(key, Any))
        if checked is _WRONG:
            raise ValueError(
                f"{where} key {key} must be {_type_name(hints.get(key, Any))}, got {value!r}"
            )
        _check_sign(key, checked, where)
        changes[key] = checked
    return dataclasses.replace(cfg, **changes)


_WRONG = object()
""":func:`_checked_value`'s answer for a value of the wrong type."""


def _checked_value(value: Any, hint: Any) -> Any:
    """``value`` as the type ``hint`` says (int -> float, list -> tuple), or :data:`_WRONG`."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint is Any or hint is object:
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        for arg in (a for a in args if a is not type(None)):
            checked = _checked_value(value, arg)
            if checked is not _WRONG:
                return checked
        return _WRONG
    if hint is bool:
        return value if isinstance(value, bool) else _WRONG
    if hint is int:
        return value if isinstance(value, int) and not isinstance(value, bool) else _WRONG
    if hint is float:
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        return float(value) if ok else _WRONG
    if hint is str:
        return value if isinstance(value, str) else _WRONG
    if origin is tuple:
        if not isinstance(value, list | tuple):
            return _WRONG
        item = args[0] if args else Any
        items = [_checked_value(v, item) for v in value]
        return _WRONG if any(v is _WRONG for v in items) else tuple(items)
    if origin is dict or hint is dict:
        return value if isinstance(value, dict) else _WRONG
    return value  # a type this check does not know: the trainer's own checks decide


def _type_name(hint: Any) -> str:
    """How an error message names the type ``hint``."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_type_name(a) for a in args)
    if origin is tuple:
        return f"a list of {_type_name(args[0]) if args else 'values'}"
    if origin is dict or hint is dict:
        return "a JSON object"
    names = {bool: "true or false", int: "an integer", float: "a number", str: "a string",
             type(None): "null"}  # fmt: skip
    return names.get(hint, getattr(hint, "__name__", str(hint)))


def _check_sign(key: str, value: Any, where: str) -> None:
    """Refuse a size, step size or budget of :data:`POSITIVE_KEYS` that is not > 0 (and one of
    :data:`NON_NEGATIVE_KEYS` below 0)."""
    values = value if isinstance(value, tuple) else (value,)
    numbers = [v for v in values if isinstance(v, int | float) and not isinstance(v, bool)]
    if key in POSITIVE_KEYS and any(v <= 0 for v in numbers):
        raise ValueError(f"{where} key {key} must be > 0, got {value!r}")
    if key in NON_NEGATIVE_KEYS and any(v < 0 for v in numbers):
        raise ValueError(f"{where} key {key} must be >= 0, got {value!r}")
    if key in UNIT_INTERVAL_KEYS and any(not 0 <= v <= 1 for v in numbers):
        raise ValueError(f"{where} key {key} must be in [0, 1], got {value!r}")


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
    """Write ``policy.json``, which tells :func:`load_policy` which trainer reads the folder
    (and which observation version the policy was trained on), and the reference the env
    tracked (robot, skill, fingerprint, file: ``mimic eval`` warns when an env tracks
    another)."""
    from mimic_envs.envs.observations import OBSERVATION_VERSION
    from mimic_envs.envs.reference_record import reference_record

    record = {"trainer": trainer, "env_id": env_id, "obs_mode": obs_mode,
              "observation_version": OBSERVATION_VERSION}  # fmt: skip
    if "reference" not in extra:
        record["reference"] = reference_record(env_id, extra.get("env_kwargs"))
    write_json_atomic(policy_dir / POLICY_FILE, {**record, **extra})


def check_observation_version(info: dict[str, Any], where: Path) -> None:
    """Refuse a Mimic student trained on an older student observation (same size, another
    meaning: see :data:`~mimic_envs.envs.observations.OBSERVATION_VERSION`)."""
    from mimic_envs.envs.observations import OBSERVATION_VERSION

    env = str(info.get("env_id") or "").split(":")[-1]
    version = info.get("observation_version", 1)
    if (
        info.get("obs_mode") == "student"
        and env.startswith("Mimic")
        and (not isinstance(version, int) or version < OBSERVATION_VERSION)
    ):
        raise ValueError(
            f"{where} is a student trained on observation version {version} (its goal/ee_error "
            "input was the world-frame end-effector error, which the robot cannot measure); "
            f"this version is {OBSERVATION_VERSION}: distil it again (mimic distill {env} "
            "--teacher TEACHER_RUN)"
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
    if p.is_file() and p.parent.name == "checkpoints" and p.suffix in (".zip", ".pt"):
        raise FileNotFoundError(
            f"{path} is a checkpoint of the old format (weights only, written before "
            "checkpoints were policy folders) and cannot be loaded; evaluate the run's policy/ "
            "or retrain"
        )
    if p.is_file():
        raise FileNotFoundError(
            f"{path} is a file; pass the folder that holds its {POLICY_FILE} (a run folder, "
            "its policy/ or one of its checkpoints/step_<N>/ folders)"
        )
    if (p / "policy" / POLICY_FILE).is_file():
        return p / "policy"
    if (p / "config.json").is_file():
        latest = latest_checkpoint(p)
        where = f"its latest checkpoint: {latest}" if latest else "it has no checkpoint yet"
        raise FileNotFoundError(
            f"{path} is an unfinished run (no policy/ yet); {where}{replaced_note(p)}"
        )
    if not p.exists():
        raise FileNotFoundError(
            f"policy folder not found: {path}; pass the --out folder of `mimic train` (or "
            "`mimic distill`) or its policy/ subfolder"
        )
    raise FileNotFoundError(
        f"no {POLICY_FILE} in {path}; pass the --out folder of `mimic train` or its policy/ "
        "subfolder"
    )


def latest_checkpoint(run_dir: str | Path) -> Path | None:
    """``run_dir/checkpoints/step_<N>`` of the largest N that holds a ``policy.json`` (None:
    no such checkpoint)."""
    folders = Path(run_dir).glob(f"checkpoints/step_*/{POLICY_FILE}")
    steps = {int(f.parent.name[5:]): f.parent for f in folders if f.parent.name[5:].isdigit()}
    return steps[max(steps)] if steps else None


def device_problem(device: str) -> str | None:
    """Why torch cannot use ``device`` on this machine (one clause), or None when it can.

    Raises:
        ImportError: torch is not installed (the message names the ``[train]`` extra).
    """
    if device == "auto":  # SB3's own default: CUDA when there is one, else the CPU
        return None
    from mimic_envs.extras import require_modules

    require_modules(f"device {device!r}", ["torch"])
    import torch

    try:
        parsed = torch.device(device)
    except (RuntimeError, TypeError) as exc:
        return str(exc)
    if parsed.type == "cuda" and not torch.cuda.is_available():
        return "this machine has no CUDA device (use cpu)"
    if parsed.type == "cuda" and (parsed.index or 0) >= torch.cuda.device_count():
        return f"only {torch.cuda.device_count()} CUDA device(s)"
    if parsed.type == "mps" and not torch.backends.mps.is_available():
        return "this machine has no MPS device (use cpu)"
    return None


def read_policy_info(policy_dir: str | Path) -> dict[str, Any]:
    """Read ``policy.json`` of a policy folder (or of ``RUN/policy`` given the run folder).

    Raises:
        FileNotFoundError: no ``policy.json`` (:func:`policy_folder`).
        ValueError: ``policy.json`` is not a JSON object naming its trainer and observation
            mode (a truncated or hand-broken file).
    """
    path = policy_folder(policy_dir) / POLICY_FILE
    try:
        info = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise corrupt_file_error(path, exc) from None
    if not isinstance(info, dict):
        raise ValueError(f"{path} is not a JSON object; re-export or retrain")
    missing = [k for k in ("trainer", "obs_mode") if not isinstance(info.get(k), str)]
    if missing:
        raise ValueError(f"{path} names no {', '.join(missing)}; re-export or retrain")
    return info


def corrupt_file_error(path: Path, exc: BaseException) -> ValueError:
    """The one-line error of a policy file that does not load: ``<path> is unreadable or
    corrupt (<exception type>); re-export or retrain``."""
    kind = type(exc).__name__
    return ValueError(f"{path} is unreadable or corrupt ({kind}); re-export or retrain")


def prepare_run_folder(out_dir: str | Path, overwrite: bool = False) -> None:
    """Make ``out_dir`` ready for a new run: refuse one that holds an earlier run (any of
    :data:`RUN_ENTRIES`), or with ``overwrite`` delete that run's entries (other files stay;
    inside ``checkpoints/`` only the ``step_<N>`` folders go). A trainer replaces a run with
    :func:`move_run_aside` instead, which can put it back.

    Raises:
        FileExistsError: ``out_dir`` is a file, holds an earlier run and ``overwrite`` is
            False, holds entries of a run but no run's ``config.json`` (not a mimic run:
            refused even with ``overwrite``), or holds a ``.replaced-*`` folder a killed run
            left (:func:`replaced_note`).
    """
    out = Path(out_dir)
    check_run_folder(out, overwrite)
    if overwrite:
        for entry in _run_entries(out):
            _remove(entry)


def check_run_folder(out_dir: str | Path, overwrite: bool = False) -> None:
    """Refuse what :func:`prepare_run_folder` refuses; changes nothing on disk."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise FileExistsError(f"run folder {out} is a file; pass another --out")
    leftover = replaced_runs(out)
    if leftover:
        raise FileExistsError(
            f"run folder {out} holds {leftover[-1].name}/, an earlier run that --overwrite moved "
            f"aside for a run that was killed before its first checkpoint: restore it with "
            f"`{_restore_command(out, leftover[-1])}`, or delete it, then train again"
        )
    found = [name for name in RUN_ENTRIES if (out / name).exists()]
    if not found:
        return
    if not overwrite:
        raise FileExistsError(
            f"run folder {out} already holds a run ({', '.join(found)}); pass --overwrite "
            "(overwrite=True) to replace it, or choose another --out"
        )
    if not is_run_config(out / "config.json"):
        raise FileExistsError(
            f"{out} holds {', '.join(found)} but no config.json of a mimic run, so it is not "
            "replaced even with --overwrite; choose another --out"
        )


def is_run_config(path: str | Path) -> bool:
    """True when ``path`` is a run's ``config.json`` (a JSON object naming its ``trainer`` and
    holding its ``config``), as :func:`write_run_config` writes it."""
    try:
        record = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return False
    return (
        isinstance(record, dict)
        and isinstance(record.get("trainer"), str)
        and isinstance(record.get("config"), dict)
    )


def _run_entries(out: Path) -> list[Path]:
    """The entries of the run in ``out``: config.json, policy/, tb/ and checkpoints/step_<N>/."""
    entries = [out / name for name in ("config.json", "policy", "tb") if (out / name).exists()]
    ckpts = out / "checkpoints"
    if ckpts.is_dir() and not ckpts.is_symlink():
        entries += sorted(p for p in ckpts.iterdir() if _is_step_name(p.name))
    return entries


def _is_step_name(name: str) -> bool:
    return name.startswith("step_") and name[5:].isdigit()


def _remove(entry: Path) -> None:
    if entry.is_dir() and not entry.is_symlink():
        shutil.rmtree(entry)
    else:
        entry.unlink(missing_ok=True)


def replaced_runs(out_dir: str | Path) -> list[Path]:
    """The ``.replaced-*`` folders in ``out_dir``, oldest first (:func:`move_run_aside`)."""
    out = Path(out_dir)
    if not out.is_dir():
        return []
    return sorted(p for p in out.glob(REPLACED_PREFIX + "*") if p.is_dir())


def replaced_note(out_dir: str | Path) -> str:
    """``"; <DIR>/.replaced-<UTC>/ holds ...: restore it with `...`"`` when a run killed after an
    ``--overwrite`` left one (else ``""``): the clause an error about ``out_dir`` ends with."""
    leftover = replaced_runs(out_dir)
    if not leftover:
        return ""
    return (
        f"; {leftover[-1]} holds the run an --overwrite replaced (the replacing run was killed): "
        f"restore it with `{_restore_command(Path(out_dir), leftover[-1])}`"
    )


def _restore_command(out: Path, aside: Path) -> str:
    """The shell line that puts the run in ``aside`` back into ``out``."""
    return (
        f"cd {shlex.quote(str(out))} && rm -rf config.json policy tb checkpoints/step_* && "
        f"cp -a {shlex.quote(aside.name)}/. . && rm -rf {shlex.quote(aside.name)}"
    )


def move_run_aside(out_dir: str | Path) -> Path | None:
    """Move the run in ``out_dir`` (:func:`check_run_folder` with ``overwrite`` passed) into
    ``out_dir/.replaced-<UTC>/``, keeping its layout; returns that folder (None: no run there).
    :func:`restore_replaced_run` puts it back; deleting the folder drops it for good."""
    out = Path(out_dir)
    entries = _run_entries(out)
    if not entries:
        return None
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    aside = Path(tempfile.mkdtemp(prefix=f"{REPLACED_PREFIX}{stamp}-", dir=out))
    for entry in entries:
        dest = aside / entry.relative_to(out)
        dest.parent.mkdir(parents=True, exist_ok=True)
        os.replace(entry, dest)
    with contextlib.suppress(OSError):  # an emptied checkpoints/ goes too (other files stay)
        (out / "checkpoints").rmdir()
    return aside


def restore_replaced_run(out_dir: str | Path, aside: str | Path) -> None:
    """Put the run :func:`move_run_aside` moved into ``aside`` back into ``out_dir``, deleting
    the entries the replacing run wrote there (it saved no checkpoint)."""
    out, aside = Path(out_dir), Path(aside)
    for entry in _run_entries(out):
        _remove(entry)
    for entry in _run_entries(aside):
        dest = out / entry.relative_to(aside)
        dest.parent.mkdir(parents=True, exist_ok=True)
        os.replace(entry, dest)
    shutil.rmtree(aside, ignore_errors=True)


_STAGING: set[Path] = set()
"""The temporary folders :func:`write_policy_folder` is filling now."""


def write_policy_folder(target: str | Path, write: Callable[[Path], None]) -> Path:
    """Write the policy folder ``target`` whole or not at all: ``write(folder)`` fills a new
    temporary sibling (``policy.json`` last), which then replaces ``target`` (the old one moved
    aside, the new one renamed in, the old one deleted). A ``write`` that fails (an error, a
    Ctrl-C) leaves ``target`` as it was. Called again inside ``write`` for the folder being
    filled, it just calls its ``write``.

    Raises:
        OSError: writing failed (a full disk: the message names ``target``).
        ValueError: ``write`` wrote no ``policy.json``.
    """
    target = Path(target)
    if target in _STAGING:
        write(target)
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=f".{target.name}.writing-", dir=target.parent))
    _STAGING.add(stage)
    try:
        write(stage)
        if not (stage / POLICY_FILE).is_file():
            raise ValueError(f"the trainer wrote no {POLICY_FILE} into {target}")
        _swap_in(stage, target)
    except OSError as exc:
        named = exc.filename is None or Path(exc.filename).is_relative_to(stage)
        if not named:
            raise
        raise OSError(exc.errno, exc.strerror or str(exc), str(target)) from exc
    finally:
        _STAGING.discard(stage)
        shutil.rmtree(stage, ignore_errors=True)
    return target


def _swap_in(stage: Path, target: Path) -> None:
    """Rename ``stage`` to ``target``; an old ``target`` is moved aside first and deleted
    after (put back if the rename in fails)."""
    if not target.exists() or (target.is_dir() and not any(target.iterdir())):
        os.replace(stage, target)  # a rename replaces an empty folder
        return
    old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old-", dir=target.parent))
    os.rmdir(old)  # a fresh name to move the old folder to
    os.replace(target, old)
    try:
        os.replace(stage, target)
    except BaseException:
        os.replace(old, target)
        raise
    shutil.rmtree(old, ignore_errors=True)
