"""Run an exported policy in the simulator with numpy + onnxruntime only (no torch).

    mimic export runs/trot-student -o policy.onnx
    python -m mimic_envs.onnx_run policy.onnx [--episodes 5] [--json figures.json]

This is what a robot's control loop does every 20 ms: build the observation the policy was
trained on (here the Mimic env builds it, from the simulated state and the reference), run
the ONNX model on it, and turn the action into PD targets (here the env does, with the
scaling that ``policy.json`` documents). It prints the tracking figures of ``mimic eval``
(the paper's mean squared errors E_RP ... E_AV, nominal and randomized), robustness, and the
model's inference time, and checks that torch was never imported (exit status 1 if it was).
An env it cannot make (an id that is not registered, an unreadable reference) is one
``error:`` line and exit status 2; an env that tracks another reference than the policy was
trained on (the description's ``reference``) is one ``warning:`` line, as in ``mimic eval``.
``examples/run_onnx_policy.py`` is a copy of this entry point to start a script from.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from mimic_envs.evaluation import (
    TRACKING_KEYS,
    condition_env_kwargs,
    evaluate_policy,
    tracking_coverage_note,
)
from mimic_envs.export import DESCRIPTION_FILE, described_model
from mimic_envs.ground.files import write_json_atomic
from mimic_envs.onnx_policy import REFERENCE_WARNING, OnnxPolicy


class EnvUnavailableError(LookupError):
    """The env a policy's description names cannot be made here."""


def probe_env(policy: OnnxPolicy, env_kwargs: dict[str, Any]) -> str | None:
    """Make the policy's env once (the nominal condition) and return the line saying that it
    tracks another reference than the policy was trained on (None: the same one).

    Raises:
        EnvUnavailableError: the id is not registered, or the env cannot be made.
    """
    import gymnasium as gym

    env_id = policy.env_id
    short = env_id.split(":")[-1]
    where = policy.description_path
    if short not in gym.registry:
        known = sorted(k for k in gym.registry if k.startswith("Mimic"))
        raise EnvUnavailableError(
            f"{where} names env {env_id!r}, which is not registered (an unknown id, or its "
            f"reference file could not be read); known: {', '.join(known)}"
        )
    try:
        env = gym.make(f"mimic_envs:{short}", **condition_env_kwargs(policy, env_kwargs))
    except (gym.error.Error, ValueError, OSError, TypeError, KeyError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise EnvUnavailableError(f"cannot make {env_id} (named in {where}): {first}") from None
    try:
        return policy.reference_change(env)
    finally:
        env.close()


def _model_and_description(model: Path, description: Path | None) -> tuple[Path, Path | None]:
    """The ONNX file and description that ``model`` names: the file itself, or the folder
    ``mimic export`` wrote (the model its ``policy.json`` names).

    Raises:
        FileNotFoundError: no such file, or a folder without an export in it.
    """
    if not model.is_dir():
        if not model.exists():
            raise FileNotFoundError(f"ONNX model not found: {model}; pass the .onnx file that "
                                    "`mimic export` wrote, or its folder")  # fmt: skip
        return model, description
    desc = description or model / DESCRIPTION_FILE
    named = described_model(desc) if desc.is_file() else None
    if not isinstance(named, str):
        raise FileNotFoundError(
            f"{model} is a folder without an export ({desc.name} naming its model_file); pass "
            "the .onnx file that `mimic export` wrote, or its folder"
        )
    return desc.parent / named, desc


def main(argv: list[str] | None = None) -> int:
    """Run the exported policy named in ``argv`` (default: ``sys.argv[1:]``); the exit
    status: 0, 1 torch was imported, 2 the model or its description is refused."""
    p = argparse.ArgumentParser(
        prog="python -m mimic_envs.onnx_run", description=__doc__.splitlines()[0]
    )
    p.add_argument(
        "model", type=Path, help="the .onnx file written by `mimic export`, or its folder"
    )
    p.add_argument("--episodes", type=int, default=5, help="nominal episodes (default 5)")
    p.add_argument("--robustness-episodes", type=int, help="randomized episodes (default: same)")
    p.add_argument("--seed", type=int, default=0, help="episode seed (default 0)")
    p.add_argument("--json", type=Path, help="also write the figures to this file")
    p.add_argument("--description", type=Path, help="its description (default: beside it)")
    args = p.parse_args(argv)

    try:
        model, description = _model_and_description(args.model, args.description)
        policy = OnnxPolicy(model, description=description)
    except (ValueError, OSError) as exc:  # refused, missing or unreadable
        print(f"error: {exc}", file=sys.stderr)
        return 2
    d = policy.description
    if not d:
        print(
            f"error: no description beside {args.model}; export with `mimic export`",
            file=sys.stderr,
        )
        return 2
    if args.json is not None and args.json.resolve() == policy.description_path.resolve():
        print(
            f"error: --json {args.json} is the policy's description; choose another file",
            file=sys.stderr,
        )
        return 2
    env_kwargs = {k: v for k, v in d["env_kwargs"].items() if k != "obs_mode"}
    try:
        change = probe_env(policy, env_kwargs)
    except EnvUnavailableError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if change:
        print(f"warning: {args.model}: {change}", file=sys.stderr)
    obs = np.zeros(d["input"]["shape"][1], dtype=np.float32)
    t0 = time.perf_counter()
    for _ in range(200):
        policy.act(obs)
    act_ms = (time.perf_counter() - t0) / 200 * 1e3

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=REFERENCE_WARNING)  # printed above
        figures = evaluate_policy(
            d["env_id"],
            policy,
            episodes=args.episodes,
            robustness_episodes=args.robustness_episodes,
            seed=args.seed,
            env_kwargs=env_kwargs,
        )
    figures["onnx_act_ms"] = act_ms
    figures["torch_imported"] = "torch" in sys.modules
    figures["model"] = str(args.model)

    print(f"{d['env_id']}: {d['trainer']} policy, obs_mode {d['obs_mode']}, "
          f"{d['input']['shape'][1]} -> {d['output']['shape'][1]}, {d['robot']}")  # fmt: skip
    print(f"{'condition':<12}" + "".join(f"{k:>10}" for k in TRACKING_KEYS))
    for label, prefix in (("nominal", ""), ("randomized", "randomized_")):
        if prefix + "E_RP" in figures:
            print(f"{label:<12}" + "".join(f"{figures[prefix + k]:>10.4f}" for k in TRACKING_KEYS))
            note = tracking_coverage_note(figures, prefix)  # what the E_* of the row cover
            if note:
                print(f"{'':<12}{note}")
    print(
        f"episode length {figures['episode_length_s']:.2f} s, ends {figures['termination_reasons']}"
    )
    if "success_rate" in figures:
        print(f"success {figures['success_rate']:.2f}, time to failure "
              f"{figures['time_to_failure']:.2f}")  # fmt: skip
    print(f"onnxruntime act: {act_ms:.3f} ms; torch imported: {figures['torch_imported']}")
    if args.json:
        write_json_atomic(args.json, figures)
    return 1 if figures["torch_imported"] else 0


if __name__ == "__main__":
    sys.exit(main())
