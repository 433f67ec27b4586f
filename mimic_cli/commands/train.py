"""``mimic train ENV_ID --trainer NAME``: train a policy with a trainer plug-in."""

from __future__ import annotations

import argparse
import contextlib
import inspect
import json
import shlex
import signal
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mimic_cli.arguments import did_you_mean, unknown_env_id, user_path

if TYPE_CHECKING:
    from mimic_envs.trainers import TrainResult

NAME = "train"
HELP = "train a policy on a Mimic env with a trainer plug-in (sb3-ppo, torchrl-ppo, ...)"
ORDER = 40


# Literal so that `mimic --help` imports no trainer; tests check it against the configs.
STEPS_HELP = (
    "environment steps (default: the trainer's total_steps, 2000000 for sb3-ppo and "
    "torchrl-ppo, 500000 for dagger)"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("env_id", help="e.g. MimicGo2-Trot-v0 (see `mimic list`)")
    p.add_argument(
        "--trainer",
        help="trainer plug-in name (default sb3-ppo, or the trainer of a run's config.json "
        "given to --config)",
    )
    p.add_argument("--steps", type=int, help=STEPS_HELP)
    p.add_argument(
        "--out", type=user_path, help="run folder (default runs/<env>-<trainer>-s<seed>)"
    )
    p.add_argument(
        "--seed", type=int, help="training seed (default 0, or the seed of a --config run)"
    )
    p.add_argument(
        "--config",
        type=user_path,
        help="JSON or TOML file of trainer overrides, or a run's config.json (reruns that "
        "run: its trainer, seed, config and env_kwargs; flags still win)",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one trainer config field (JSON value), e.g. --set num_envs=4",
    )
    p.add_argument(
        "--env-arg",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="env constructor argument (JSON value), e.g. --env-arg reference=ref.npz "
        "or --env-arg control__reference_feedforward=true",
    )
    p.add_argument(
        "--backend",
        choices=("mujoco", "warp"),
        help="physics of the batched env (torchrl-ppo): mujoco (CPU, default) or warp "
        '(MuJoCo Warp on --device; pip install "mimicagent[gpu]")',
    )
    p.add_argument(
        "--device",
        help="torch device of the trainer (and the warp env), e.g. cuda:0 (default: the "
        "trainer's config device, cpu)",
    )
    p.add_argument("--teacher", type=user_path, help="teacher policy folder (dagger)")
    p.add_argument(
        "--randomize",
        action=argparse.BooleanOptionalAction,
        help="domain randomization and observation noise while training, as the paper trains "
        "(default on; --no-randomize trains on the nominal model)",
    )
    add_overwrite(p)
    p.add_argument(
        "--resume",
        type=user_path,
        metavar="RUN",
        help="continue the sb3-ppo or torchrl-ppo run in folder RUN from its latest checkpoint, "
        "with its recorded trainer, config, seed and env arguments, in RUN; --steps is then "
        "the new total (default: the steps RUN was asked for, when it stopped short of them)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


RESUME_FIXED = ("config", "set", "env_arg", "seed", "out", "randomize", "teacher", "backend",
                "device", "overwrite")  # fmt: skip
"""Flags that --resume refuses: a resumed run keeps what its config.json records."""


def resume_run(args: argparse.Namespace) -> int:
    """``mimic train ENV --resume RUN [--steps S]``: continue RUN in RUN (one clear line for a
    folder that is no run, another trainer's run, dagger, or a flag that would change it)."""
    from mimic_envs.output_paths import check_output_folder
    from mimic_envs.trainers import read_config_file

    given = [name for name in RESUME_FIXED if getattr(args, name, None) not in (None, [], False)]
    if given:
        flags = ", ".join("--" + name.replace("_", "-") for name in given)
        raise ValueError(f"--resume continues {args.resume} with its recorded config, seed and "
                         f"env arguments; drop {flags}")  # fmt: skip
    from mimic_envs.trainers.run_folder import refuse_if_in_use

    if args.resume.exists():  # a file, or a folder that cannot be written: one line
        check_output_folder(args.resume, "--resume")
    refuse_if_in_use(args.resume)  # a run training there now (a second --resume)
    path = args.resume / "config.json"
    if not path.is_file():
        raise FileNotFoundError(f"{args.resume} is not a training run (no config.json); pass "
                                "the --out folder of a `mimic train` run to --resume")  # fmt: skip
    recorded = read_config_file(path).get("trainer")
    if args.trainer and args.trainer != recorded:
        raise ValueError(f"{args.resume} is a {recorded} run, not a {args.trainer} one; drop "
                         f"--trainer {args.trainer}")  # fmt: skip
    if recorded == "dagger":
        raise ValueError(f"{args.resume} is a dagger run, which cannot be resumed (its dataset "
                         "is not saved); distil a new run")  # fmt: skip
    trainer = trainer_named(str(recorded))
    if "resume" not in inspect.signature(trainer.train).parameters:
        raise ValueError(f"trainer {recorded} cannot resume a run; train a new one")
    result = guarded(args.resume, lambda: trainer.train(
        args.env_id, None, args.resume, steps=args.steps, progress=not args.no_progress,
        resume=args.resume))  # fmt: skip
    return report(args, result)


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM (a time-out, ``docker stop``, Slurm) stops the run as Ctrl-C does, so the trainer
    saves its last finished update; the previous handler is back afterwards."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def guarded(out: Path, train: Callable[[], TrainResult]) -> TrainResult:
    """``train()`` with SIGTERM taken as Ctrl-C (:func:`sigterm_as_interrupt`); when it fails
    before its first checkpoint, the earlier run an ``--overwrite`` moved aside comes back
    (:func:`~mimic_envs.trainers.run_folder.abandon_run`)."""
    from mimic_envs.trainers.run_folder import abandon_run

    try:
        with sigterm_as_interrupt():
            return train()
    except BaseException:
        abandon_run(out)
        raise


def add_overwrite(p: argparse.ArgumentParser) -> None:
    """``--overwrite``: replace the earlier run in ``--out`` (else such a folder is refused)."""
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="train into an --out that holds an earlier run: its policy/, checkpoints/step_*, "
        "tb/ and config.json are moved aside to OUT/.replaced-<UTC>/ once the new run has "
        "started, deleted once it saves a scheduled checkpoint or finishes, moved back if it "
        "fails before its first checkpoint or is stopped before its first update, and kept "
        "aside (with the line that restores it) when a later Ctrl-C saves the new run "
        "(without --overwrite such a folder is refused; a folder that holds no mimic run's "
        "config.json, or whose checkpoints/ links to step folders, is refused even with it)",
    )


def trainer_named(name: str) -> Any:
    """The trainer plug-in ``name`` (:func:`~mimic_envs.trainers.get_trainer`); an unknown name
    is one line that also names the installed trainers close to it (``sb3ppo`` -> ``sb3-ppo``).
    """
    from mimic_envs.trainers import available_trainers, get_trainer

    try:
        return get_trainer(name)
    except LookupError as exc:
        installed = available_trainers()
        hint = did_you_mean(name, installed) if name not in installed else ""
        if not hint:
            raise
        raise LookupError(f"{exc}; {hint}") from None


def parse_pairs(items: list[str], flag: str) -> dict:
    """``KEY=VALUE`` strings -> dict, values parsed as JSON where they parse."""
    out = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep:
            raise ValueError(f"{flag} expects KEY=VALUE, got {item!r}")
        try:
            out[key.strip()] = json.loads(raw)
        except json.JSONDecodeError:
            out[key.strip()] = raw
    return out


def run_record(args: argparse.Namespace) -> dict | None:
    """The record of the run whose ``config.json`` is --config (it names its ``trainer`` and
    holds its ``config``), or None for a plain file of overrides (or no --config)."""
    from mimic_envs.trainers import read_config_file

    if not getattr(args, "config", None):
        return None
    data = read_config_file(args.config)
    is_run = isinstance(data.get("trainer"), str) and isinstance(data.get("config"), dict)
    return data if is_run else None


def apply_run_record(args: argparse.Namespace, record: dict | None) -> dict:
    """Take the trainer and seed of a --config run unless the flags name them, and return
    the env_kwargs it ran with (less ``obs_mode``, which the trainer derives from its config;
    less its randomize keys when --randomize / --no-randomize is given).

    Raises:
        ValueError: --trainer names another trainer than the run's.
    """
    if record is None:
        args.trainer = args.trainer or "sb3-ppo"
        args.seed = 0 if args.seed is None else args.seed
        return {}
    if args.trainer and args.trainer != record["trainer"]:
        raise ValueError(
            f"--config {args.config} is the config.json of a {record['trainer']} run, not of "
            f"{args.trainer}; drop --trainer {args.trainer} or pass another --config"
        )
    args.trainer = record["trainer"]
    if args.seed is None:
        args.seed = int(record.get("seed") or 0)
    env_kwargs = {k: v for k, v in (record.get("env_kwargs") or {}).items() if k != "obs_mode"}
    if args.randomize is not None:
        env_kwargs = {k: v for k, v in env_kwargs.items() if k not in RANDOMIZE_KEYS}
    return env_kwargs


def parse_overrides(args: argparse.Namespace) -> dict:
    """Trainer overrides from --config (a file of overrides, or a run's config.json: its
    ``config``) and --set (later ones win)."""
    from mimic_envs.trainers import read_config_file

    overrides = read_config_file(args.config) if args.config else {}
    record = run_record(args)
    if record is not None:
        overrides = dict(record["config"])
    overrides.update(parse_pairs(args.set, "--set"))
    if getattr(args, "teacher", None):
        overrides["teacher"] = str(args.teacher)
    for key in ("backend", "device"):  # --backend / --device: trainer config fields
        if getattr(args, key, None):
            overrides[key] = getattr(args, key)
    return overrides


def check_trainer_flags(args: argparse.Namespace) -> None:
    """--backend / --device are fields of some trainers' configs: name the trainers that have
    one when the chosen trainer does not (instead of an unknown-config-key error)."""
    import dataclasses

    from mimic_envs.trainers import available_trainers, get_trainer

    def fields(name: str) -> set[str]:
        cls = get_trainer(name).config_class
        return {f.name for f in dataclasses.fields(cls)} if dataclasses.is_dataclass(cls) else set()

    for flag in ("backend", "device"):
        if getattr(args, flag, None) and flag not in fields(args.trainer):
            having = [name for name in available_trainers() if flag in fields(name)]
            raise ValueError(
                f"--{flag} is a setting of {' and '.join(having) or 'no trainer'}, not of "
                f"{args.trainer}" + (f"; add --trainer {having[0]}" if having else "")
            )


RANDOMIZE_KEYS = ("randomize", "randomization__enabled")
"""The --env-arg keys that --randomize / --no-randomize also set."""


def apply_randomize(env_kwargs: dict, flag: bool | None) -> None:
    """Set ``env_kwargs["randomize"]`` from --randomize / --no-randomize (``flag``; None when
    neither was given: on), unless an --env-arg sets it or ``randomization__enabled``.

    Raises:
        ValueError: the flag contradicts such an --env-arg.
    """
    for key in RANDOMIZE_KEYS:
        if key in env_kwargs and flag is not None and bool(env_kwargs[key]) != flag:
            given = "--randomize" if flag else "--no-randomize"
            raise ValueError(
                f"{given} contradicts --env-arg {key}={json.dumps(env_kwargs[key])}; "
                "drop one of them"
            )
    if not any(key in env_kwargs for key in RANDOMIZE_KEYS):
        env_kwargs["randomize"] = True if flag is None else flag


def check_device(device: str | None, flag: str = "--device", trainer: str | None = None) -> None:
    """A device that torch cannot use here is one clear error (naming ``flag``, the argument
    that set it) before training starts; so is a missing torch (naming ``trainer``, whose
    device it is, and the ``[train]`` extra)."""
    if not device:
        return
    from mimic_envs.extras import require_modules
    from mimic_envs.trainers.base import device_problem

    require_modules(f"trainer {trainer!r}" if trainer else f"{flag} {device}", ["torch"])
    problem = device_problem(device)
    if problem:
        raise ValueError(f"{flag} {device}: {problem}")


def run(args: argparse.Namespace) -> int:
    import gymnasium as gym

    import mimic_envs  # noqa: F401  (registers the env ids)
    from mimic_envs.envs.config import VECTOR_ENV_KEYWORDS, check_keys, make_config
    from mimic_envs.output_paths import check_output_folder
    from mimic_envs.trainers.base import check_run_folder
    from mimic_envs.trainers.run_folder import refuse_if_in_use

    if args.steps is not None and args.steps <= 0:
        raise ValueError(f"--steps must be a positive number of env steps, got {args.steps}")
    if args.env_id.split(":")[-1] not in gym.registry:
        raise unknown_env_id(args.env_id, (k for k in gym.registry if k.startswith("Mimic")))
    if getattr(args, "resume", None) is not None:
        return resume_run(args)
    if getattr(args, "teacher", None) is not None:
        from mimic_cli.policy_check import check_robot, policy_record

        env = args.env_id.split(":")[-1]
        check_robot(policy_record(args.teacher), env, args.teacher, "distil it on")
    recorded_env = apply_run_record(args, run_record(args))
    trainer = trainer_named(args.trainer)
    check_trainer_flags(args)
    config = trainer.make_config(args.env_id, parse_overrides(args))
    out = args.out or Path("runs") / f"{args.env_id.split(':')[-1]}-{args.trainer}-s{args.seed}"
    env_kwargs = {**recorded_env, **parse_pairs(args.env_arg, "--env-arg")}
    config_env = getattr(config, "env_kwargs", None) or {}
    if args.randomize is not None or not any(k in config_env for k in RANDOMIZE_KEYS):
        apply_randomize(env_kwargs, args.randomize)  # else the config's randomize stands
    # Check the env arguments (--env-arg over the config's env_kwargs, as the trainer merges
    # them) here: a bad one is then one clear error before the run folder changes, not a
    # traceback from every worker process the trainer starts. (Only the overrides: dagger
    # completes the constructor arguments from its teacher's run.)
    merged = {**config_env, **env_kwargs}
    constructor = {"robot", "skill", "reference", "obs_mode", "render_mode", "randomize", "config"}
    overrides = {k: v for k, v in merged.items() if k not in constructor}
    for key in ("num_envs", "num_threads", "backend", "device"):
        if key in overrides:  # the trainer makes the env with its own
            flag = f"--{key}" if key in ("backend", "device") else f"--set {key}="
            raise ValueError(f"--env-arg {key}= is the trainer's to set: pass {flag}...")
    if "max_episode_steps" in overrides:  # the trainers' envs take the episode length
        raise ValueError(
            "--env-arg max_episode_steps=K: set the episode length instead, --env-arg "
            "termination__episode_length_s=S (S = K x 0.02 s at the default 50 Hz control)"
        )
    if "autoreset_mode" in overrides:
        raise ValueError(
            "--env-arg autoreset_mode= is the trainer's to set: the trainers run SAME_STEP "
            "autoreset (what SB3 and torchrl expect)"
        )
    check_keys(overrides, VECTOR_ENV_KEYWORDS, args.env_id.split(":")[-1])
    make_config(None, **overrides)
    reference = merged.get("reference")
    if (
        isinstance(reference, str)
        and reference.endswith(".npz")
        and not (Path(reference).expanduser().is_file())
    ):
        raise FileNotFoundError(f"reference file not found: {reference} (--env-arg reference=)")
    if getattr(args, "teacher", None) is not None:  # the teacher learnt another motion?
        from mimic_cli.policy_check import policy_record, warn_reference_change
        from mimic_envs.envs.reference_record import reference_of

        record = policy_record(args.teacher)
        teacher_env = {**(record.get("env_kwargs") or {}), **merged}
        try:
            tracked = reference_of(args.env_id, teacher_env)
        except (ValueError, LookupError, OSError):
            tracked = None  # the run's own checks say what is wrong with it
        if tracked is not None:
            warn_reference_change(record, tracked, args.teacher)
    check_device(getattr(args, "device", None), trainer=args.trainer)
    if getattr(args, "device", None) is None:  # a --set or --config device: check it too
        check_device(getattr(config, "device", None), "the config's device", args.trainer)
    overwrite = bool(getattr(args, "overwrite", False))
    check_output_folder(out, "--out")  # a file there, a read-only folder: one line naming --out
    refuse_if_in_use(out)  # a run training there now: one line naming its pid
    check_run_folder(out, overwrite)  # an earlier run there: one line before training
    extra = {}
    if "overwrite" in inspect.signature(trainer.train).parameters:
        extra["overwrite"] = overwrite  # the trainer replaces the run itself (after its checks)

    def train() -> TrainResult:
        return trainer.train(args.env_id, config, out, seed=args.seed, steps=args.steps,
                             env_kwargs=env_kwargs, progress=not args.no_progress,
                             **extra)  # fmt: skip

    if overwrite and not extra:  # a plug-in written before overwrite existed
        return report(args, replacing(out, lambda: guarded(out, train)))
    return report(args, guarded(out, train))


def replacing(out: Path, train: Callable[[], TrainResult]) -> TrainResult:
    """Run ``train()`` of a plug-in without ``overwrite`` into ``out`` with the earlier run there
    moved aside (:func:`~mimic_envs.trainers.replaced_run.move_run_aside`): deleted when the
    run finishes; when it stops (an error, Ctrl-C), moved back if the run saved neither a
    checkpoint nor a policy, else kept aside, with the line that restores it."""
    import shutil
    import sys

    from mimic_envs.trainers.interrupt_save import signals_held
    from mimic_envs.trainers.policy_records import POLICY_FILE, latest_checkpoint
    from mimic_envs.trainers.replaced_run import (
        MOVING_NOTE,
        kept_aside_line,
        move_run_aside,
        moved_aside_line,
        restore_replaced_run,
    )

    aside = None
    try:
        with signals_held(MOVING_NOTE, redeliver=True):  # a Ctrl-C stops the run after it
            aside = move_run_aside(out)
        if aside is not None:
            print(moved_aside_line(out, aside), file=sys.stderr)
        result = train()
    except BaseException:
        saved = latest_checkpoint(out) or (out / "policy" / POLICY_FILE).is_file()
        if aside is not None and saved:
            print(kept_aside_line(out, aside), file=sys.stderr)  # the new run's work stays too
        elif aside is not None:
            restore_replaced_run(out, aside)
            print(f"the run in {out} stopped before its first checkpoint: the earlier run there "
                  "is back", file=sys.stderr)  # fmt: skip
        raise
    if aside is not None:
        shutil.rmtree(aside, ignore_errors=True)
    return result


def report(args: argparse.Namespace, result: TrainResult) -> int:
    """Print what a run trained and where its policy is."""
    start = result.resumed_from
    steps = f"{result.env_steps} steps" if not start else (
        f"{result.env_steps - start} more steps ({start} -> {result.env_steps})")  # fmt: skip
    print(f"trained {steps} in {result.seconds:.0f} s ({result.steps_per_second:.0f} steps/s)")
    for key in ("charts/episode_reward", "charts/step_reward"):
        if key in result.metrics:
            print(f"  {key}: {result.metrics[key]:.3f}")
    print(f"policy: {result.policy_dir}")
    policy = shlex.quote(str(result.policy_dir))
    print(f"evaluate: mimic eval {shlex.quote(args.env_id)} --policy {policy}")
    return 0
