"""``mimic eval ENV_ID --policy DIR``: tracking errors, gait and robustness of a policy.

``--policy`` is a training run (or its ``policy/`` folder), or an export of ``mimic export``
(the ``.onnx`` file, or the folder whose ``policy.json`` names it), run with onnxruntime
through :class:`~mimic_envs.onnx_policy.OnnxPolicy`.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import warnings
from typing import Any

from mimic_cli.arguments import unknown_env_id, user_path

NAME = "eval"
HELP = "evaluate a trained policy: tracking errors, gait analysis, robustness"
ORDER = 50


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("env_id", help="e.g. MimicGo2-Trot-v0")
    p.add_argument(
        "--policy",
        type=user_path,
        required=True,
        help="policy folder (or the run folder), or an exported .onnx (or its folder)",
    )
    p.add_argument("--episodes", type=int, default=5, help="nominal episodes (default 5)")
    p.add_argument(
        "--robustness-episodes", type=int, help="randomized episodes (default: --episodes)"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the first episode (default: 0)")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.add_argument(
        "--video",
        type=user_path,
        help="write the first episode with the reference ghost (.mp4/.gif)",
    )
    p.add_argument("--overwrite", action="store_true", help="replace an existing --video file")
    p.add_argument("--no-progress", action="store_true", help="no progress bar while drawing")


def clean(value):
    """NaN/inf -> None so the output is strict JSON."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: clean(v) for k, v in value.items()}
    return value


def run(args: argparse.Namespace) -> int:
    import gymnasium as gym

    import mimic_envs  # noqa: F401  (registers the env ids)
    from mimic_cli.policy_check import (
        check_fits,
        check_robot,
        exported_model,
        exported_record,
        policy_record,
        warn_reference_change,
    )
    from mimic_envs.evaluation import action_nan_note, condition_env_kwargs, evaluate_policy
    from mimic_envs.onnx_policy import REFERENCE_WARNING
    from mimic_envs.trainers import load_policy

    if args.episodes <= 0:
        raise ValueError(f"--episodes must be >= 1, got {args.episodes}")
    if args.robustness_episodes is not None and args.robustness_episodes < 0:
        raise ValueError(f"--robustness-episodes must be >= 0, got {args.robustness_episodes}")
    if args.video is not None:  # its extension and writer modules, before the evaluation
        from mimic_envs.video import check_video_path

        check_video_path(args.video, "--video", overwrite=args.overwrite)
    short = args.env_id.split(":")[-1]
    if short not in gym.registry:
        raise unknown_env_id(args.env_id, (k for k in gym.registry if k.startswith("Mimic")))
    exported = exported_model(args.policy)
    if exported is not None:  # mimic export's ONNX file: onnxruntime, no torch
        from mimic_envs.onnx_policy import OnnxPolicy

        policy = OnnxPolicy(*exported)
        info = exported_record(policy, args.policy)
        check_robot(info, short, args.policy)
    else:
        info = policy_record(args.policy)
        check_robot(info, short, args.policy)
        policy = load_policy(args.policy)
    # the recorded env arguments (policy.json, else the run's config.json); evaluate_policy
    # merges them and forces each condition's switches (condition_env_kwargs), here too
    env_kwargs = dict(info.get("env_kwargs") or {})
    nominal = condition_env_kwargs(policy, env_kwargs, "nominal")
    probe = gym.make(f"mimic_envs:{short}", **nominal)
    try:
        check_fits(policy, info, probe, short, args.policy)
        warn_reference_change(info, probe.unwrapped.reference, args.policy)
    finally:
        probe.close()
    with warnings.catch_warnings():  # an OnnxPolicy's reference warning: printed above
        warnings.filterwarnings("ignore", message=REFERENCE_WARNING)
        figures = clean(
            evaluate_policy(
                args.env_id,
                policy,
                episodes=args.episodes,
                robustness_episodes=args.robustness_episodes,
                seed=args.seed,
                env_kwargs=env_kwargs,
            )
        )
    if args.video:
        from mimic_envs.evaluation import inference_threads
        from mimic_envs.video import record_rollout, render_rollout

        with inference_threads():  # as evaluate_policy's rollouts: one thread
            rollout = record_rollout(args.env_id, policy, seed=args.seed, env_kwargs=env_kwargs)
        robot = probe.unwrapped.robot_spec.name
        render_rollout(rollout, robot, args.video, progress=not args.no_progress)
        figures["video"] = str(args.video)
    figures["policy"] = str(args.policy)
    figures["trainer"] = info.get("trainer")
    nan_note = action_nan_note(figures)
    if nan_note:  # stderr, so that --json stays parseable
        print(f"warning: {nan_note}", file=sys.stderr)
    if args.json:
        print(json.dumps(json_figures(figures), indent=2))
        return 0
    f = {k: _fmt(v) for k, v in figures.items()}
    print(f"{args.env_id}  policy {args.policy} ({info.get('trainer')}, obs {policy.obs_mode})")
    print(*tracking_lines(figures), sep="\n")
    print(
        f"reward    {f['imitation_reward_per_step']} imitation per step (max "
        f"{f['max_imitation_reward_per_step']}); episode {f['episode_reward']} over "
        f"{f['episode_length_s']} s; ends: {figures['termination_reasons']}"
    )
    if "mean_velocity" in figures:
        print(
            f"gait      mean vel {f['mean_velocity']} m/s (ref {f['commanded_velocity']}), "
            f"vel MAE {f['velocity_error']}, periodic stability {f['periodic_stability']}, "
            f"stance duty {f['stance_duty']} %, cycle {f['cycle_duration_frames']} "
            f"+- {f['cycle_duration_std']} frames"
        )
    if "success_rate" in figures:
        print(
            f"robust    success {f['success_rate']}, time to failure {f['time_to_failure']}, "
            f"distance {f['distance_travelled']}"
        )
    if args.video:
        print(f"video     {args.video}")
    return 0


def json_keys() -> list[str]:
    """Every key of ``mimic eval --json``, in its order: the nominal figures (the gait ones of
    a cyclic reference), the randomized ones, the video and the policy."""
    from mimic_envs.evaluation import PER_STEP_KEYS, RANDOMIZED_PREFIX, TRACKING_KEYS

    tracking = [*TRACKING_KEYS, *PER_STEP_KEYS.values(), "tracked_s", "episode_s",
                "tracked_fraction", "ended_in_failure", "action_nan_fraction"]  # fmt: skip
    gait = ["mean_velocity", "velocity_error", "periodic_stability", "stance_duty",
            "cycle_duration_frames", "cycle_duration_std", "commanded_velocity"]  # fmt: skip
    return [
        "env_id", "episodes", "episodes_requested", "nominal_deterministic", *tracking,
        "episode_reward", "episode_length_s", "imitation_reward_per_step",
        "max_imitation_reward_per_step", "termination_reasons", *gait, "conditions",
        *(RANDOMIZED_PREFIX + k for k in tracking), "robustness_episodes", "success_rate",
        "time_to_failure", "distance_travelled", "video", "policy", "trainer",
    ]  # fmt: skip


def json_figures(figures: dict[str, Any]) -> dict[str, Any]:
    """``figures`` with every key of :func:`json_keys` (null where not measured: the gait of
    a non-cyclic reference, the randomized figures of ``--robustness-episodes 0``, no
    ``--video``); ``robustness_episodes`` is 0 when none ran."""
    out = {key: figures.get(key) for key in json_keys()}
    if out["robustness_episodes"] is None:
        out["robustness_episodes"] = 0
    return out | {k: v for k, v in figures.items() if k not in out}  # keys added later


def tracking_lines(figures: dict) -> list[str]:
    """The tracking block of the text report: the E_* of each condition, then what they cover.

    E_* over episodes that ended in a failure are printed in brackets, ``[0.001]``: a policy
    that falls at once has few, small errors to average, and its figures must not read as a
    good result next to those of a policy that completes the episode.
    """
    from mimic_envs.evaluation import TRACKING_KEYS, tracking_complete, tracking_coverage_note

    lines = []
    for label, prefix in (("nominal", ""), ("randomized", "randomized_")):
        if prefix + "E_RP" not in figures:
            continue
        complete = tracking_complete(figures, prefix)
        values = [_fmt(figures.get(prefix + k)) for k in TRACKING_KEYS]
        if not complete:
            values = [f"[{v}]" for v in values]
        head = f"{label} (MSE{'' if complete else ', incomplete'})"
        start = "tracking  " if not prefix else "          "
        pairs = zip(TRACKING_KEYS, values, strict=True)
        lines.append(f"{start}{head:<30}" + "  ".join(f"{k} {v}" for k, v in pairs))
        note = tracking_coverage_note(figures, prefix)
        if not prefix:
            note = "; ".join(x for x in (note, nominal_note(figures)) if x)
        if note:
            lines.append("          " + note)
    return lines


def nominal_note(figures: dict) -> str:
    """What the nominal figures pool: how many distinct rollouts, and why."""
    n, asked = figures["episodes"], figures.get("episodes_requested", figures["episodes"])
    if figures.get("nominal_deterministic"):
        return (
            f"nominal episodes are deterministic: 1 distinct rollout ({asked} requested; "
            "phase 0, no randomization, a deterministic policy)"
        )
    return f"nominal episodes: {n} rollout{'s' if n != 1 else ''}"


def _fmt(v) -> str:
    return "n/a" if v is None else f"{v:.4g}" if isinstance(v, float) else str(v)
