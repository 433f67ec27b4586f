"""A policy folder's ``policy.json``: writing it, finding the policy folder of a path, reading
and checking its record, and the latest checkpoint of a run.

``policy.json`` names the trainer that wrote it, so :func:`mimic_envs.trainers.load_policy`
can ask that trainer to load it, whatever RL library it used.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from mimic_envs.ground.files import write_json_atomic
from mimic_envs.trainers.replaced_run import replaced_note

__all__ = [
    "POLICY_FILE",
    "check_observation_version",
    "checkpoint_steps",
    "corrupt_file_error",
    "latest_checkpoint",
    "policy_folder",
    "read_policy_info",
    "write_policy_info",
]

POLICY_FILE = "policy.json"


def write_policy_info(
    policy_dir: Path, trainer: str, env_id: str, obs_mode: str, **extra: Any
) -> None:
    """Write ``policy.json``, which tells :func:`~mimic_envs.trainers.load_policy` which
    trainer reads the folder (and which observation version the policy was trained on), and
    the reference the env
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


def checkpoint_steps(run_dir: str | Path) -> dict[int, Path]:
    """The checkpoints of a run: ``{N: run_dir/checkpoints/step_<N>}`` for each one that holds
    a ``policy.json``."""
    folders = Path(run_dir).glob(f"checkpoints/step_*/{POLICY_FILE}")
    return {int(f.parent.name[5:]): f.parent for f in folders if f.parent.name[5:].isdigit()}


def latest_checkpoint(run_dir: str | Path) -> Path | None:
    """``run_dir/checkpoints/step_<N>`` of the largest N that holds a ``policy.json`` (None:
    no such checkpoint)."""
    steps = checkpoint_steps(run_dir)
    return steps[max(steps)] if steps else None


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
