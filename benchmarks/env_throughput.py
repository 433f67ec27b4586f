"""Env throughput: MimicEnv against bare MuJoCo physics of the same model, and Ant-v5.

Measures, in one run and for each robot: bare ``mj_step`` x ``frame_skip`` on the env's own
model (the physics floor), ``env.step`` in teacher and student modes (through ``gym.make``,
so with Gymnasium's wrappers), Gymnasium's ``Ant-v5`` as a peer with its own bare physics, and
a 2-process ``gymnasium.vector.AsyncVectorEnv`` of each. Every measurement is repeated
``--repeats`` times, interleaved, and the best is kept (robust to other load on the machine).
The ratio env / bare is the share of time left to physics; the target is >= 0.70 for teacher.

The bare loop replays exactly the physics of the env's own run (the same states after each
reset and the same controls), so the difference is the env's Python work: actions, reference
lookup, observations, reward, termination, resets and Gymnasium's wrappers. The Mimic envs
hold the default pose (zero action) by default: episodes end by pose deviation as the
reference trots away. Ant-v5 gets uniform random actions.

    python benchmarks/env_throughput.py [--steps 3000] [--repeats 3] [--num-envs 2]
"""

from __future__ import annotations

import dataclasses
import functools
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from _common import parse_args, save_bar_plot, save_results

import mimic_envs
from mimic_envs.envs import registered_ids
from mimic_envs.envs.synthetic import trot_reference
from mimic_envs.references import write_npz_atomic


@dataclass
class Args:
    env_ids: str = "MimicGo2-Trot-v0,MimicGo2W-Trot-v0"
    """Comma-separated Mimic ids (a missing built-in falls back to a synthetic trot)."""
    steps: int = 3000
    """Control steps per measurement (per sub-env for the vector env)."""
    repeats: int = 3
    """Interleaved repetitions; the best throughput of each measurement is reported."""
    num_envs: int = 2
    """Processes of the AsyncVectorEnv (0 skips the vector measurements)."""
    policy: str = "zero"
    """Mimic actions: "zero" (hold the default pose) or "random" (uniform in [-1, 1])."""
    seed: int = 0
    """Seed for resets and random actions."""
    peer: str = "Ant-v5"
    """Gymnasium peer env ("" skips it)."""


def _fallback(env_id: str, folder: Path) -> tuple[str, dict[str, Any]]:
    """(id, kwargs) to make ``env_id``, or a synthetic trot when that id is not registered."""
    if env_id in registered_ids():
        return env_id, {}
    robot = "go2w" if env_id.startswith("MimicGo2W") else "go2"
    path = write_npz_atomic(trot_reference(robot), folder / f"{robot}_trot.npz", overwrite=True)
    print(f"note: {env_id} is not registered; using a synthetic trot ({path})")
    return f"Mimic{'Go2W' if robot == 'go2w' else 'Go2'}-Custom-v0", {"reference": str(path)}


def _actions(space: gym.spaces.Box, policy: str, n: int, seed: int) -> np.ndarray:
    if policy == "zero":
        return np.zeros((n, *space.shape), dtype=np.float32)
    rng = np.random.default_rng(seed)
    return rng.uniform(space.low, space.high, size=(n, *space.shape)).astype(np.float32)


def time_env(env: gym.Env, actions: np.ndarray, seed: int) -> float:
    """Steps per second of ``env.step`` over ``actions`` (resets included)."""
    env.reset(seed=seed)
    for a in actions[:50]:  # warm-up
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    env.reset(seed=seed)
    t0 = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return len(actions) / (time.perf_counter() - t0)


def record_physics(env: gym.Env, actions: np.ndarray, seed: int) -> list[tuple[Any, np.ndarray]]:
    """Replay ``actions`` through ``env`` as :func:`time_env` does, recording the physics input
    of every step: the controls, and the full state after each reset (``None`` otherwise)."""
    u = env.unwrapped
    d = u.data

    def state() -> tuple[np.ndarray, ...]:
        return d.qpos.copy(), d.qvel.copy(), d.qacc_warmstart.copy(), d.act.copy()

    env.reset(seed=seed)
    out, fresh = [], state()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        out.append((fresh, d.ctrl.copy()))
        fresh = None
        if term or trunc:
            env.reset()
            fresh = state()
    return out


def time_bare(env: gym.Env, actions: np.ndarray, seed: int) -> float:
    """Steps per second of bare ``mj_step(model, data, nstep=frame_skip)`` on the very states
    and controls the env's own run visits (resets restore the recorded state; each step writes
    the recorded controls, as the env does), so both simulate the same physics."""
    u = env.unwrapped
    record = record_physics(env, actions, seed)
    model, frame_skip = u.model, u.frame_skip
    data = mujoco.MjData(model)
    t0 = time.perf_counter()
    for fresh, ctrl in record:
        if fresh is not None:
            data.qpos[:], data.qvel[:], data.qacc_warmstart[:], data.act[:] = fresh
        data.ctrl[:] = ctrl
        mujoco.mj_step(model, data, nstep=frame_skip)
    return len(record) / (time.perf_counter() - t0)


def time_vector(make: Any, num_envs: int, actions: np.ndarray, seed: int) -> float:
    """Total steps per second of an AsyncVectorEnv of ``num_envs`` processes."""
    venv = gym.vector.AsyncVectorEnv([make] * num_envs)
    try:
        venv.reset(seed=seed)
        batch = np.repeat(actions[:, None], num_envs, axis=1)
        for a in batch[:50]:
            venv.step(a)
        t0 = time.perf_counter()
        for a in batch:
            venv.step(a)
        return num_envs * len(actions) / (time.perf_counter() - t0)
    finally:
        venv.close()


def main() -> None:
    args = parse_args(Args, __doc__)
    os.environ.setdefault("MUJOCO_GL", "egl")
    tmp = Path(tempfile.mkdtemp(prefix="env_throughput_"))

    # ---- build every measurement as (name, group, function) ----
    plan: list[tuple[str, str, Any]] = []
    for env_id in [e for e in args.env_ids.split(",") if e]:
        make_id, kwargs = _fallback(env_id, tmp)
        envs = {m: gym.make(make_id, obs_mode=m, **kwargs) for m in ("teacher", "student")}
        acts = _actions(envs["teacher"].action_space, args.policy, args.steps, args.seed)
        plan.append((f"{env_id} bare mj_step x{envs['teacher'].unwrapped.frame_skip}", env_id,
                     functools.partial(time_bare, envs["teacher"], acts, args.seed)))  # fmt: skip
        for mode, env in envs.items():
            plan.append((f"{env_id} {mode}", env_id,
                         functools.partial(time_env, env, acts, args.seed)))  # fmt: skip
        if args.num_envs:
            make = functools.partial(gym.make, make_id, obs_mode="teacher", **kwargs)
            timer = functools.partial(time_vector, make, args.num_envs, acts, args.seed)
            plan.append((f"{env_id} teacher AsyncVectorEnv", env_id, timer))
    if args.peer:
        peer = gym.make(args.peer)
        acts = _actions(peer.action_space, "random", args.steps, args.seed)
        plan.append((f"{args.peer} bare mj_step x{peer.unwrapped.frame_skip}", args.peer,
                     functools.partial(time_bare, peer, acts, args.seed)))  # fmt: skip
        plan.append((args.peer, args.peer, functools.partial(time_env, peer, acts, args.seed)))
        if args.num_envs:
            make = functools.partial(gym.make, args.peer)
            timer = functools.partial(time_vector, make, args.num_envs, acts, args.seed)
            plan.append((f"{args.peer} AsyncVectorEnv", args.peer, timer))

    best: dict[str, float] = {}
    for r in range(args.repeats):
        for name, _, fn in plan:
            sps = fn()
            best[name] = max(best.get(name, 0.0), sps)
        print(f"repeat {r + 1}/{args.repeats} done")

    # ---- report ----
    rows = []
    for name, group, _ in plan:
        bare = next(best[n] for n, g, _ in plan if g == group and "bare" in n)
        procs = args.num_envs if "AsyncVectorEnv" in name else 1
        sps = best[name]
        rows.append({
            "name": name, "group": group, "processes": procs,
            "perf/steps_per_sec": sps, "perf/us_per_step": 1e6 / sps,
            "perf/ratio_to_bare": sps / bare / procs,
        })  # fmt: skip
    print()
    print(f"{'measurement':48s} {'procs':>5s} {'steps/s':>9s} {'us/step':>8s} {'env/bare':>8s}")
    for row in rows:
        print(f"{row['name']:48s} {row['processes']:5d} {row['perf/steps_per_sec']:9.0f} "
              f"{row['perf/us_per_step']:8.1f} {row['perf/ratio_to_bare']:8.2f}")  # fmt: skip
    print("(vector rows: steps/s summed over processes; env/bare per process vs 1-process bare)")
    path = save_results("env_throughput", dataclasses.asdict(args) | {"cpus": os.cpu_count(),
                        "mimicagent": mimic_envs.__version__}, rows)  # fmt: skip
    labels = [f"{r['name']} ({r['processes']}p)" for r in rows]
    plot = save_bar_plot(path.with_suffix(".png"), labels, [r["perf/steps_per_sec"] for r in rows],
                         "env steps / s", "env.step vs bare mj_step vs Ant-v5")  # fmt: skip
    print(f"wrote {path}" + (f" and {plot}" if plot else ""))


if __name__ == "__main__":
    main()
