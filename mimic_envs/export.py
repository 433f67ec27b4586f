"""Export a trained policy for deployment: one ONNX file plus ``policy.json`` (``mimic export``).

The ONNX graph maps a batch of raw observations, ``obs`` (B, obs_dim) float32, exactly as the
env produces them for the policy's ``obs_mode``, to ``action`` (B, act_dim) float32 in
[-1, 1]: the training-time observation normalization (subtract, divide, clip), the MLP and
the trainer's deterministic action head are all inside, so a robot needs only an ONNX runtime
and the description in ``policy.json``:

* ``robot``, ``joint_order`` (the action's and the joint channels' order: 12 leg joints,
  then the Go2-W wheels; not the MuJoCo ``qpos`` order on the Go2-W, nor the Unitree SDK's
  motor order: map joints by name), ``actuators``;
* ``action``: how an action becomes PD targets, ``q* = offset + scale * a`` for the legs
  (clipped to ``joint_lower`` / ``joint_upper``), ``w* = scale * a`` for the Go2-W wheels
  (clipped to the wheel velocity limit), with the numbers;
* ``control``: control rate (Hz), physics time step and steps per control step;
* ``pd_gains``: leg kp / kd and torque limits, wheel velocity gain kv and torque limit;
* ``observation``: mode, size, and every channel's name, slice, size, unit and meaning, the
  history length and the layout of one history frame;
* ``reference``: the training run's record of the reference it was trained on (robot, skill,
  fingerprint, file), and ``reference_file``: that reference written beside the model
  (``<model stem>.reference.npz``), so that users of the export can check the env they run
  on tracks the same motion and a robot can build the goal inputs from it (``model_file`` and
  the reference file are named relative to the description's folder: their names when the
  description lies beside the model);
* ``goal`` (students): how the ``goal/*`` block is made from that file, one control step
  ahead (:mod:`mimic_envs.goal_observation` computes it), and ``kinematics``: the leg
  forward-kinematics constants its ``goal/ee_error_body`` channel needs;
* ``observation_version``: the observation version the policy was trained on
  (:data:`~mimic_envs.envs.observations.OBSERVATION_VERSION`), also in the ONNX file's own
  metadata (:data:`METADATA_KEYS`), which :class:`~mimic_envs.onnx_policy.OnnxPolicy` checks.

Built-in trainers (``sb3-ppo``, ``torchrl-ppo``, ``dagger``) are supported: their policies are
plain MLPs, written as ONNX operators one by one (:mod:`mimic_envs.onnx_graph`; no torch exporter).
Run an exported policy with :class:`mimic_envs.onnx_policy.OnnxPolicy` (numpy + onnxruntime).
"""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mimic_envs.ground.files import write_bytes_atomic, write_json_atomic
from mimic_envs.onnx_graph import INPUT_NAME, OUTPUT_NAME, build_onnx, input_size, policy_ops

REFERENCE_SUFFIX = ".reference.npz"
"""The reference file beside an exported model: ``<model stem>.reference.npz``."""
CHANNEL_NOTES = {
    "proprio/last_action": "; the zero action at an episode's first step",
}
"""What the export adds to a channel's meaning (the robot must know it, the env implies it)."""
JOINT_ORDER_NOTE = (
    "12 leg joints (FL, FR, RL, RR x hip, thigh, calf), then the Go2-W wheels (FL, FR, RL, RR): "
    "not the MuJoCo qpos order on the Go2-W (it interleaves each leg's wheel) nor the Unitree "
    "SDK's motor order; map joints by name"
)

FORMATS = ("onnx",)
DESCRIPTION_FILE = "policy.json"
METADATA_KEYS = ("observation_version", "env_id", "obs_mode", "trainer")
"""Keys of the ONNX file's ``metadata_props``, each from the source's ``policy.json``: they
travel with the model, so :class:`~mimic_envs.onnx_policy.OnnxPolicy` can refuse a student of
an older observation version even without its description."""
UNVERSIONED = 1
"""The observation version of a ``policy.json`` that records none (written before versions)."""
TEACHER_WARNING = (
    "this policy acts on obs_mode='teacher' observations, privileged simulator state a real "
    "robot does not measure: it cannot be deployed; distil it first (mimic distill ENV "
    "--teacher RUN) and export the student"
)


@dataclass(frozen=True)
class ExportResult:
    """What :func:`export_policy` wrote."""

    model_path: Path
    description_path: Path
    reference_path: Path
    trainer: str
    obs_mode: str
    obs_dim: int
    act_dim: int
    reference_is_training: bool = True
    """False when the run's recorded reference file no longer holds the motion it was trained
    on, so that ``reference_path`` holds the env's reference (with a :class:`UserWarning`)."""


# ------------------------------------------------------------------- policy.json


def describe_deployment(env: Any) -> dict[str, Any]:
    """Robot, joint order, action scaling, control rate, gains and observation layout of a
    Mimic env (``gym.make(...)``, built with the policy's own env arguments)."""
    from mimic_envs.envs.observations import CHANNEL_DOCS

    u = env.unwrapped
    spec, cfg, model = u.robot_spec, u.config, u.model
    mapper = u.core.actions
    nw = spec.num_wheels
    joints = list(spec.joint_names) + list(spec.wheel_joint_names)
    ff = cfg.control.reference_feedforward
    legs = {
        "formula": (
            "q_target = q_reference_next + scale * a" if ff else "q_target = offset + scale * a"
        ),
        "offset": None if ff else [float(v) for v in spec.default_pose],
        "scale": [float(v) for v in mapper.leg_action_scale],
        "unit": "rad",
        "joint_lower": [float(v) for v in spec.joint_lower],
        "joint_upper": [float(v) for v in spec.joint_upper],
        "clip": "q_target is clipped to [joint_lower, joint_upper]",
    }
    action: dict[str, Any] = {
        "size": mapper.num_actions,
        "range": [-1.0, 1.0],
        "order": joints,
        "legs": legs,
    }
    if nw:
        wff = cfg.control.wheel_feedforward
        action["wheels"] = {
            "formula": "w_target = w_reference_next + scale * a" if wff else "w_target = scale * a",
            "scale": mapper.wheel_action_scale,
            "unit": "rad/s",
            "limit": float(spec.wheel_velocity_limit),
            "clip": "w_target is clipped to +-limit",
        }
    gains: dict[str, Any] = {
        "legs": {
            "law": "tau = kp (q_target - q) - kd dq, clipped to +-torque_limit",
            "kp": [float(v) for v in spec.kp],
            "kd": [float(v) for v in spec.kd],
            "unit": "kp N m/rad, kd N m s/rad, torque N m",
            "torque_limit": [float(v) for v in spec.torque_limit],
        }
    }
    if nw:
        gains["wheels"] = {
            "law": "tau = kv (w_target - w), clipped to +-torque_limit",
            "kv": float(spec.wheel_kv),
            "torque_limit": float(spec.wheel_torque_limit),
            "unit": "kv N m s/rad, torque N m",
        }
    layout = u.obs_layout
    mode = cfg.observation.mode
    if mode == "dict":
        raise ValueError("export a policy that acts on one observation, not obs_mode='dict'")
    channels = []
    for name, sl in layout.items():
        unit, meaning = CHANNEL_DOCS.get(name, ("-", ""))
        meaning += CHANNEL_NOTES.get(name, "")
        channels.append(
            {"name": name, "start": sl.start, "stop": sl.stop, "size": sl.stop - sl.start,
             "unit": unit, "meaning": meaning}
        )  # fmt: skip
    observation: dict[str, Any] = {
        "mode": mode,
        "size": int(env.observation_space.shape[0]),
        "channels": channels,
        "frames": "body = simulated base frame, ref body = reference base frame; quaternions "
        "(w, x, y, z); joints in joint_order",
    }
    if "history" in layout:
        layouts = u.core.layouts
        observation["history"] = {
            "length": cfg.observation.history_length,
            "frame": history_frame(layouts),
            "frame_size": len(layouts.student_proprio_index),
            "order": "oldest first; at reset every frame is the first observation's",
        }
    return {
        "robot": spec.name,
        "joint_order": joints,
        "joint_order_note": JOINT_ORDER_NOTE,
        "actuators": list(spec.actuator_names),
        "action": action,
        "control": {
            "rate_hz": 1.0 / u.dt,
            "physics_timestep_s": float(model.opt.timestep),
            "physics_steps_per_control_step": int(u.frame_skip),
        },
        "pd_gains": gains,
        "observation": observation,
    }


def history_frame(layouts: Any) -> list[str]:
    """The channels of one history frame, in order: those whose pool columns make up
    ``layouts.student_proprio_index`` (:class:`~mimic_envs.envs.observations.Layouts`)."""
    owner = {col: n for n, sl in layouts.pool.items() for col in range(sl.start, sl.stop)}
    return list(dict.fromkeys(owner[col] for col in layouts.student_proprio_index.tolist()))


def is_training_record(path: Path) -> bool:
    """True when ``path`` is the ``policy.json`` a trainer wrote (it names a trainer and no
    exported ``model_file``): a description must never replace it."""
    try:
        info = json.loads(path.read_text())
    except (OSError, ValueError):
        return False
    return isinstance(info, dict) and "trainer" in info and "model_file" not in info


def described_model(path: Path) -> str | None:
    """The ``model_file`` that the description ``path`` names (None: no such file or key)."""
    try:
        return json.loads(path.read_text()).get("model_file")
    except (OSError, ValueError, AttributeError):
        return None


def default_description_path(model: Path) -> Path:
    """Where the description of ``model`` goes: ``policy.json`` beside it, unless that file
    describes another model of the folder or is a trainer's own record (an export into a
    policy folder); then ``<model stem>.json`` (``policy.onnx.json`` for a model named
    ``policy.onnx``): two exports in one folder keep a description each."""
    shared = model.with_name(DESCRIPTION_FILE)
    taken = described_model(shared) not in (None, model.name) or is_training_record(shared)
    if shared.is_file() and taken:
        own = model.with_suffix(".json")
        return own if own != shared else model.with_name(model.name + ".json")
    return shared


# ------------------------------------------------------------------- the whole export


def export_policy(
    run_dir: str | Path,
    out: str | Path,
    *,
    fmt: str = "onnx",
    description: str | Path | None = None,
    overwrite: bool = False,
) -> ExportResult:
    """Export the policy of a training run (student of ``mimic distill`` or teacher of
    ``mimic train``) to ``out`` and its description to ``description`` (default:
    :func:`default_description_path`: ``policy.json`` beside ``out``, or ``<stem>.json`` when
    ``policy.json`` describes another model there). The reference the policy was trained on
    goes to ``<out stem>.reference.npz`` (:func:`reference_path`), named in the description.

    A policy of ``obs_mode`` "teacher" is exported with a :class:`UserWarning`
    (:data:`TEACHER_WARNING`: it needs privileged state) and ``"deployable": false`` in its
    description.

    Raises:
        FileNotFoundError: no policy in ``run_dir``.
        FileExistsError: an output exists and ``overwrite`` is False, or an output is a file
            of a training run's policy folder (its ``policy.json`` or weights), whatever
            ``overwrite`` says.
        ValueError: an unknown format or trainer, or a corrupt policy file.
    """
    import gymnasium as gym

    import mimic_envs  # noqa: F401  (registers the env ids)
    from mimic_envs.envs.reference_record import training_reference
    from mimic_envs.goal_observation import goal_entries
    from mimic_envs.references import write_npz_atomic
    from mimic_envs.trainers import load_policy, policy_folder, read_policy_info

    if fmt not in FORMATS:
        raise ValueError(f"unknown export format {fmt!r}; supported: {', '.join(FORMATS)}")
    out = Path(out)
    desc_path = Path(description) if description else default_description_path(out)
    if out.resolve() == desc_path.resolve():
        raise ValueError(f"the description {desc_path} would overwrite the model; pass another")
    ref_path = reference_path(out)
    if desc_path.resolve() == ref_path.resolve():
        raise ValueError(f"the description {desc_path} would overwrite the reference; pass another")
    _refuse_training_files(run_dir, (out, desc_path, ref_path))
    for path in (out, desc_path, ref_path):
        if path.exists() and not overwrite:
            other = described_model(path) if path == desc_path else None
            if other not in (None, relative_to_description(out, desc_path)):
                raise FileExistsError(
                    f"{path} describes {other}; pass --description FILE for {out.name}'s "
                    "description, or choose another -o folder"
                )
            raise FileExistsError(
                f"{path} exists; pass --overwrite (overwrite=True) or choose another -o (out)"
            )
    info = read_policy_info(run_dir)
    policy = load_policy(run_dir)
    if info["obs_mode"] == "teacher":
        warnings.warn(TEACHER_WARNING, UserWarning, stacklevel=2)
    env_id = info["env_id"]
    make_id = env_id if ":" in env_id else f"mimic_envs:{env_id}"
    env_kwargs = {**(info.get("env_kwargs") or {}), "obs_mode": info["obs_mode"]}
    env_kwargs.pop("randomize", None)  # the deployment description is the nominal model's
    ref_name = relative_to_description(ref_path, desc_path)
    env = gym.make(make_id, **env_kwargs)
    try:
        deployment = describe_deployment(env)
        obs_dim = int(env.observation_space.shape[0])
        act_dim = int(env.action_space.shape[0])
        recorded, reference = training_reference(info, env.unwrapped.reference)
        goal = goal_entries(env, info["obs_mode"], ref_name, reference)
    finally:
        env.close()
    ops = policy_ops(info["trainer"], policy)
    inputs = input_size(ops)
    if inputs is not None and inputs != obs_dim:
        raise ValueError(
            f"the network of {run_dir} takes {inputs} inputs but {env_id} observes {obs_dim} with "
            f"the obs_mode={info['obs_mode']!r} its policy.json records (env arguments "
            f"{info.get('env_kwargs') or {}}): the record does not describe the network; "
            "retrain, or fix obs_mode / env_kwargs in its policy.json"
        )
    doc = f"{info['trainer']} policy for {env_id} (obs_mode {info['obs_mode']}), by mimicagent"
    version = info.get("observation_version", UNVERSIONED)
    metadata = {"observation_version": str(version), "env_id": env_id,
                "obs_mode": info["obs_mode"], "trainer": info["trainer"]}  # fmt: skip
    model = build_onnx(ops, obs_dim, act_dim, doc, metadata)
    payload = {
        "format": "onnx",
        "model_file": relative_to_description(out, desc_path),
        "input": {"name": INPUT_NAME, "shape": ["batch", obs_dim], "dtype": "float32",
                  "normalization": "inside the model: feed the raw observation"},
        "output": {"name": OUTPUT_NAME, "shape": ["batch", act_dim], "dtype": "float32",
                   "range": [-1.0, 1.0],
                   "non_finite": "a NaN action (from a NaN or infinite observation) is 0, as "
                                 "the env applies a NaN action"},
        "env_id": env_id,
        "env_kwargs": env_kwargs,
        "trainer": info["trainer"],
        "obs_mode": info["obs_mode"],
        "observation_version": version,
        "deployable": info["obs_mode"] != "teacher",
        "source": str(policy_folder(run_dir)),
        "reference": recorded,
        "reference_file": {"file": ref_name, "fingerprint": reference.fingerprint,
                           "robot": reference.robot, "skill": reference.skill},
        **deployment,
        **goal,
    }  # fmt: skip
    _write_together(
        [(out, lambda tmp: write_bytes_atomic(tmp, model.SerializeToString())),
         (ref_path, lambda tmp: write_npz_atomic(reference, tmp, overwrite=True)),
         (desc_path, lambda tmp: write_json_atomic(tmp, payload))]
    )  # fmt: skip
    return ExportResult(
        out, desc_path, ref_path, info["trainer"], info["obs_mode"], obs_dim, act_dim,
        reference_is_training=reference.fingerprint == recorded.get("fingerprint"),
    )  # fmt: skip


def _write_together(outputs: list[tuple[Path, Callable[[Path], Any]]]) -> None:
    """Write each ``(path, write)`` to a temporary name beside ``path`` (``write(tmp)``), then
    rename them all in order (the description last); a failure removes the temporary files
    and leaves the outputs as they were."""
    temps: list[tuple[Path, Path]] = []
    try:
        for path, write in outputs:
            tmp = path.with_name(f".{path.stem}.export-{os.getpid()}{path.suffix}")
            temps.append((tmp, path))
            write(tmp)
        for tmp, path in temps:
            os.replace(tmp, path)
    finally:
        for tmp, _ in temps:
            tmp.unlink(missing_ok=True)


def relative_to_description(path: Path, description: Path) -> str:
    """``path`` as a description file names it: relative to the description's folder (its
    name when they share one), resolved against that folder by the readers
    (:class:`~mimic_envs.onnx_policy.OnnxPolicy`,
    :meth:`~mimic_envs.goal_observation.GoalObservation.from_description`)."""
    try:
        return Path(os.path.relpath(path, description.parent)).as_posix()
    except ValueError:  # another drive (Windows): no relative path
        return str(path.resolve())


def reference_path(model: Path) -> Path:
    """Where the reference of ``model`` goes: ``<model stem>.reference.npz`` beside it."""
    return model.with_name(model.stem + REFERENCE_SUFFIX)


def _refuse_training_files(run_dir: str | Path, outputs: tuple[Path, ...]) -> None:
    """Refuse an output that would replace a file a training run's policy folder needs: the
    source's ``policy.json`` and weights, or any trainer's ``policy.json`` (even with
    ``overwrite``)."""
    from mimic_envs.trainers import policy_folder

    try:
        source = policy_folder(run_dir).resolve()
        named = json.loads((source / DESCRIPTION_FILE).read_text()).get("weights")
    except (OSError, ValueError, AttributeError):
        return  # read_policy_info says what is wrong with the source
    needed = {source / n for n in (DESCRIPTION_FILE, "model.zip", "obs_norm.npz", named) if n}
    for path in outputs:
        if path.resolve() in needed or is_training_record(path):
            raise FileExistsError(
                f"{path} belongs to a training run's policy folder (its policy.json or "
                "weights); write the export elsewhere (-o OTHER/policy.onnx) or pass "
                "--description FILE"
            )
