"""Env throughput: the batched MimicVecEnv against its physics limit, MimicEnv, Ant-v5.

Measures, in one run and for each robot:

- ``MimicEnv`` through ``gym.make`` (teacher and student modes) and beside it the bare
  ``mj_step`` x ``frame_skip`` of the very states and controls that run visited;
- the batched env (``gym.make_vec(id, num_envs=N)``, teacher mode) for every N of
  ``--num-envs-list`` and thread count of ``--threads``, and beside each its physics limit:
  ``mujoco.rollout`` of the same models, states, controls and warm starts with the same
  threads (the batched env's Python work is everything between those rollouts);
- a ``gymnasium.vector.AsyncVectorEnv`` of ``--async-envs`` ``gym.make`` processes;
- Gymnasium's ``Ant-v5`` alone and through ``gym.make_vec`` (``--peer-envs`` copies);
- the resident memory of a process holding ``--memory-envs`` randomized Go2-W robots.

Every measurement is repeated ``--repeats`` times, interleaved, and the best is kept
(robust to other load on the machine). Steps/s count robot steps (N per batched step). The
Mimic envs hold the default pose (zero action) by default: episodes end by pose deviation as
the reference trots away, so resets are part of the measurement. Ant-v5 gets random actions.

    python benchmarks/env_throughput.py [--steps 2000] [--repeats 3] [--num-envs-list 1,16,64,256]

``--backend warp`` measures the MuJoCo Warp backend instead (:func:`warp_section`): the
batched env on Warp and its bare ``backend.step`` beside the CPU backend's batched env at the
same N in the same run, for N in ``--warp-num-envs`` (default 4,16 on Warp's CPU device and
1024,4096,16384,32768 when a CUDA device is present), plus the time until the first Warp env
is ready (its kernels built or loaded from the cache, make_vec, reset and one step) and, on
CUDA, the device memory in use.
"""

from __future__ import annotations

import dataclasses
import functools
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from _common import parse_args, save_bar_plot, save_results
from mujoco import rollout

import mimic_envs
from mimic_envs.envs import registered_ids
from mimic_envs.envs.physics import usable_cores
from mimic_envs.envs.synthetic import trot_reference
from mimic_envs.references import write_npz_atomic


@dataclass
class Args:
    env_ids: str = "MimicGo2-Trot-v0,MimicGo2W-Trot-v0"
    """Comma-separated Mimic ids (a missing built-in falls back to a synthetic trot)."""
    steps: int = 2000
    """Control steps of each single-env measurement; batched runs take 4x as many robot steps,
    and at least ``batched_steps_min`` batched steps."""
    batched_steps_min: int = 200
    """Fewest batched steps of a batched measurement (N = 256 otherwise takes 31: a ratio
    over 0.2 s varies with the machine's load from one repeat to the next)."""
    repeats: int = 3
    """Interleaved repetitions; the best throughput of each measurement is reported, and the
    median (with the range) of each batched env / physics ratio."""
    num_envs_list: str = "1,16,64,256"
    """Robot counts N of the batched env ("" skips the batched measurements)."""
    threads: str = "1,all"
    """Physics thread counts of the batched env ("all": every usable core)."""
    async_envs: int = 2
    """Processes of the AsyncVectorEnv (0 skips it)."""
    policy: str = "zero"
    """Mimic actions: "zero" (hold the default pose) or "random" (uniform in [-1, 1])."""
    seed: int = 0
    """Seed for resets and random actions."""
    peer: str = "Ant-v5"
    """Gymnasium peer env ("" skips it)."""
    peer_envs: int = 16
    """Copies of the peer in ``gym.make_vec``."""
    memory_envs: int = 256
    """Randomized Go2-W robots whose process memory is measured (0 skips)."""
    backend: str = "mujoco"
    """"mujoco": the measurements above; "warp": the MuJoCo Warp section (warp_section)."""
    warp_device: str = ""
    """Device of the Warp backend ("": cuda:0 when CUDA is available, else cpu)."""
    warp_num_envs: str = ""
    """N of the Warp section ("": 4,16 on cpu; 1024,4096,16384,32768 on cuda)."""
    warp_steps: int = 20
    """Control steps per Warp-section measurement (after 3 warm-up steps)."""


POLICIES = ("zero", "random")
"""Valid ``--policy`` values."""


def _fallback(env_id: str, folder: Path) -> tuple[str, dict[str, Any]]:
    """(id, kwargs) to make ``env_id``, or a synthetic trot when that id is not registered."""
    if env_id in registered_ids():
        return env_id, {}
    robot = "go2w" if env_id.startswith("MimicGo2W") else "go2"
    path = write_npz_atomic(trot_reference(robot), folder / f"{robot}_trot.npz", overwrite=True)
    print(f"note: {env_id} is not registered; using a synthetic trot ({path})")
    return f"Mimic{'Go2W' if robot == 'go2w' else 'Go2'}-Custom-v0", {"reference": str(path)}


def _actions(space: gym.spaces.Box, policy: str, shape: tuple[int, ...], seed: int) -> np.ndarray:
    if policy == "zero":
        return np.zeros((*shape, *space.shape), dtype=np.float32)
    rng = np.random.default_rng(seed)
    return rng.uniform(space.low, space.high, size=(*shape, *space.shape)).astype(np.float32)


# ---------------------------------------------------------------------------- single env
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


def time_bare(env: gym.Env, actions: np.ndarray, seed: int) -> float:
    """Steps per second of bare ``mj_step(model, data, nstep=frame_skip)`` on the states and
    controls the env's own run visits (resets restore the recorded state)."""
    u = env.unwrapped
    env.reset(seed=seed)
    record = []
    d = u.data
    fresh = (d.qpos.copy(), d.qvel.copy())
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        record.append((fresh, u.data.ctrl.copy()))
        fresh = None
        if term or trunc:
            env.reset()
            d = u.data
            fresh = (d.qpos.copy(), d.qvel.copy())
    model, frame_skip = u.model, u.frame_skip
    data = mujoco.MjData(model)
    t0 = time.perf_counter()
    for fresh, ctrl in record:
        if fresh is not None:
            data.qpos[:], data.qvel[:] = fresh
        data.ctrl[:] = ctrl
        mujoco.mj_step(model, data, nstep=frame_skip)
    return len(record) / (time.perf_counter() - t0)


def time_async(make: Any, num_envs: int, actions: np.ndarray, seed: int) -> float:
    """Total steps per second of an AsyncVectorEnv of ``num_envs`` processes."""
    venv = gym.vector.AsyncVectorEnv([make] * num_envs)
    try:
        venv.reset(seed=seed)
        batch = np.repeat(actions[:, None], num_envs, axis=1)
        for a in batch[:20]:
            venv.step(a)
        t0 = time.perf_counter()
        for a in batch:
            venv.step(a)
        return num_envs * len(actions) / (time.perf_counter() - t0)
    finally:
        venv.close()


# --------------------------------------------------------------------------- batched env
def time_batched(
    venv: Any, actions: np.ndarray, seed: int, chunk: int = 4
) -> tuple[float, float, float]:
    """(steps/s of the batched env, steps/s of its physics alone, share of the env's step
    time spent inside its own physics call) over ``actions`` (K, N, na).

    The physics limit replays, through a rollout pool with the env's thread count, the states,
    controls and warm starts that each of the env's steps handed to the physics. A first pass
    records them (episodes are deterministic given the seed and actions); the timed pass then
    alternates ``chunk`` env steps with the replay of those same steps, so that both see the
    same load on a shared machine. The share is measured inside the timed env steps
    themselves (time in ``backend.step`` over time in ``venv.step``): unlike the replay ratio
    it does not depend on the load changing between two timings."""
    core = venv.unwrapped.core
    b = core.backend
    venv.reset(seed=seed)
    for a in actions[:3]:
        venv.step(a)
    states, ctrls, warm = [], [], []
    step = b.step

    def recording_step(ctrl: np.ndarray, nstep: int) -> np.ndarray:
        states.append(b.state.copy())
        warm.append(b.warmstart.copy())
        ctrls.append(np.repeat(ctrl[:, None, :], nstep, axis=1))
        return step(ctrl, nstep)

    b.step = recording_step
    try:
        venv.reset(seed=seed)
        for a in actions:
            venv.step(a)
    finally:
        del b.step
    pool = rollout.Rollout(nthread=b.num_threads) if b.num_threads > 1 else None
    datas = [mujoco.MjData(b.models[0]) for _ in range(b.num_threads)]
    n, fs = actions.shape[1], core.frame_skip
    out_s = np.zeros((n, fs, b.nstate))
    out_d = np.zeros((n, fs, b.models[0].nsensordata))
    kw = {"nstep": fs, "state": out_s, "sensordata": out_d, "skip_checks": True}
    env_time = phys_time = 0.0
    in_physics = [0.0]

    def timed_step(ctrl: np.ndarray, nstep: int) -> np.ndarray:
        t = time.perf_counter()
        out = step(ctrl, nstep)
        in_physics[0] += time.perf_counter() - t
        return out

    b.step = timed_step
    venv.reset(seed=seed)
    in_physics[0] = 0.0
    for lo in range(0, len(actions), chunk):
        t0 = time.perf_counter()
        for a in actions[lo : lo + chunk]:
            venv.step(a)
        t1 = time.perf_counter()
        for s, c, w in zip(states[lo : lo + chunk], ctrls[lo : lo + chunk],
                           warm[lo : lo + chunk], strict=True):  # fmt: skip
            if pool is not None:
                pool.rollout(b.models, datas, s, c, initial_warmstart=w, **kw)
            else:
                rollout.rollout(b.models, datas, s, c, initial_warmstart=w, **kw)
        phys_time += time.perf_counter() - t1
        env_time += t1 - t0
    del b.step
    if pool is not None:
        pool.close()
    steps = actions.shape[0] * n
    return steps / env_time, steps / phys_time, in_physics[0] / env_time


def memory_mib(env_id: str, num_envs: int) -> float:
    """Peak resident memory (MiB) of a fresh process holding ``num_envs`` randomized robots
    after 20 steps."""
    code = (
        "import resource, numpy as np, gymnasium as gym, mimic_envs\n"
        f"v = gym.make_vec({env_id!r}, num_envs={num_envs}, randomize=True)\n"
        "v.reset(seed=0)\n"
        "for _ in range(20): v.step(np.zeros(v.action_space.shape))\n"
        "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def _time_steps(step: Any, actions: np.ndarray, sync: Any) -> float:
    """Robot steps per second of ``step(a)`` over ``actions`` (K, N, na) after 3 warm-ups."""
    for a in actions[:3]:
        step(a)
    sync()
    t0 = time.perf_counter()
    for a in actions[3:]:
        step(a)
    sync()
    return (actions.shape[0] - 3) * actions.shape[1] / (time.perf_counter() - t0)


def _physics_only(backend: Any, ctrl: Any, nstep: int) -> Any:
    """A step function that runs only the backend's physics (the env's last controls)."""
    return lambda _actions: backend.step(ctrl, nstep)


def warp_section(args: Args, tmp: Path) -> None:
    """The MuJoCo Warp backend beside the CPU backend (see the module docstring)."""
    import torch

    device = args.warp_device or ("cuda:0" if torch.cuda.is_available() else "cpu")
    cuda = device.startswith("cuda")
    default_ns = "1024,4096,16384,32768" if cuda else "4,16"
    ns = [int(x) for x in (args.warp_num_envs or default_ns).split(",") if x]
    sync = torch.cuda.synchronize if cuda else (lambda: None)
    rows, build_s = [], None
    for env_id in [e for e in args.env_ids.split(",") if e]:
        make_id, kwargs = _fallback(env_id, tmp)
        for n in ns:
            row: dict[str, Any] = {"name": f"{env_id} N={n}", "num_envs": n, "device": device}
            t0 = time.perf_counter()
            venv = gym.make_vec(make_id, num_envs=n, vectorization_mode="vector_entry_point",
                                backend="warp", device=device, **kwargs)  # fmt: skip
            space = venv.single_action_space
            acts = _actions(space, args.policy, (args.warp_steps + 3, n), args.seed)
            venv.reset(seed=args.seed)
            venv.step(acts[0])
            sync()
            if build_s is None:  # kernels built (or loaded from the cache) by this first env
                build_s = time.perf_counter() - t0
            venv.reset(seed=args.seed)
            row["perf/warp_env_steps_per_sec"] = _time_steps(venv.step, acts, sync)
            b, core = venv.unwrapped.core.backend, venv.unwrapped.core
            ctrl = torch.as_tensor(core.ctrl, dtype=b.ctrl_buffer.dtype, device=b.device)
            physics = _physics_only(b, ctrl, core.frame_skip)
            row["perf/warp_physics_steps_per_sec"] = _time_steps(physics, acts, sync)
            if cuda:
                free, total = torch.cuda.mem_get_info()
                row["gpu_memory_used_mib"] = (total - free) / 2**20
            venv.close()
            cpu = gym.make_vec(make_id, num_envs=n, vectorization_mode="vector_entry_point",
                               **kwargs)  # fmt: skip
            cpu.reset(seed=args.seed)
            row["perf/cpu_env_steps_per_sec"] = _time_steps(cpu.step, acts, lambda: None)
            cpu.close()
            rows.append(row)
            print(row, flush=True)
    print()
    head = f"{'measurement':34s} {'device':>7s} {'warp env':>9s} {'warp phys':>9s} {'cpu env':>9s}"
    print(head + ("  GPU MiB" if cuda else ""))
    print("-" * (len(head) + (9 if cuda else 0)))
    for r in rows:
        line = (f"{r['name']:34s} {device:>7s} {r['perf/warp_env_steps_per_sec']:9.0f} "
                f"{r['perf/warp_physics_steps_per_sec']:9.0f} "
                f"{r['perf/cpu_env_steps_per_sec']:9.0f}")  # fmt: skip
        print(line + (f" {r['gpu_memory_used_mib']:8.0f}" if cuda else ""))
    print(
        f"(robot steps/s; warp phys: WarpBackend.step alone; cpu env: the mujoco backend, "
        f"{usable_cores()} usable cores; first Warp env ready (kernels built or loaded from "
        f"cache, make_vec + reset + one step) in {build_s:.0f} s; device {device}"
        f"{'' if cuda else ': no GPU measured'})"
    )
    meta = dataclasses.asdict(args) | {"cpus": usable_cores(), "device": device,
                                       "kernel_build_s": build_s}  # fmt: skip
    print(f"wrote {save_results('env_throughput_warp', meta, rows)}")


def main() -> None:
    args = parse_args(Args, __doc__)
    if args.policy not in POLICIES:
        raise SystemExit(f"error: --policy {args.policy!r}: pass one of {', '.join(POLICIES)}")
    os.environ.setdefault("MUJOCO_GL", "egl")
    tmp = Path(tempfile.mkdtemp(prefix="env_throughput_"))
    if args.backend == "warp":
        warp_section(args, tmp)
        return
    if args.backend != "mujoco":
        raise SystemExit(f"--backend {args.backend!r}: pass mujoco or warp")
    cores = usable_cores()
    thread_counts = sorted({cores if t == "all" else int(t) for t in args.threads.split(",") if t})
    ns = [int(x) for x in args.num_envs_list.split(",") if x]

    # ---- build every measurement as (name, group, N, threads, function) ----
    plan: list[tuple[str, str, int, int, Any]] = []
    for env_id in [e for e in args.env_ids.split(",") if e]:
        make_id, kwargs = _fallback(env_id, tmp)
        envs = {m: gym.make(make_id, obs_mode=m, **kwargs) for m in ("teacher", "student")}
        space = envs["teacher"].action_space
        acts = _actions(space, args.policy, (args.steps,), args.seed)
        frame_skip = envs["teacher"].unwrapped.frame_skip
        plan.append((f"{env_id} bare mj_step x{frame_skip}", env_id, 1, 1,
                     functools.partial(time_bare, envs["teacher"], acts, args.seed)))  # fmt: skip
        for mode, env in envs.items():
            plan.append((f"{env_id} {mode}", env_id, 1, 1,
                         functools.partial(time_env, env, acts, args.seed)))  # fmt: skip
        for n in ns:
            k = max(3, args.batched_steps_min, 4 * args.steps // n)
            batch_acts = _actions(space, args.policy, (k, n), args.seed)
            for th in thread_counts:
                venv = gym.make_vec(make_id, num_envs=n, num_threads=min(th, cores), **kwargs)
                timer = functools.partial(time_batched, venv, batch_acts, args.seed)
                plan.append((f"{env_id} batched N={n}", env_id, n, th, timer))
        if args.async_envs:
            make = functools.partial(gym.make, make_id, obs_mode="teacher", **kwargs)
            timer = functools.partial(time_async, make, args.async_envs, acts, args.seed)
            plan.append((f"{env_id} teacher AsyncVectorEnv N={args.async_envs} procs", env_id,
                         args.async_envs, 1, timer))  # fmt: skip
    if args.peer:
        peer = gym.make(args.peer)
        acts = _actions(peer.action_space, "random", (args.steps,), args.seed)
        plan.append(
            (args.peer, args.peer, 1, 1, functools.partial(time_env, peer, acts, args.seed))
        )
        if args.peer_envs:
            pv = gym.make_vec(args.peer, num_envs=args.peer_envs)
            pacts = _actions(peer.action_space, "random", (max(3, args.steps // 4),
                                                           args.peer_envs), args.seed)  # fmt: skip

            def time_peer(pv: Any = pv, pacts: np.ndarray = pacts) -> float:
                pv.reset(seed=args.seed)
                t0 = time.perf_counter()
                for a in pacts:
                    pv.step(a)
                return pacts.shape[0] * pacts.shape[1] / (time.perf_counter() - t0)

            plan.append((f"{args.peer} gym.make_vec N={args.peer_envs}", args.peer,
                         args.peer_envs, 1, time_peer))  # fmt: skip

    runs: dict[tuple[str, int], list[tuple[float, float | None, float | None]]] = {}
    for r in range(args.repeats):
        for name, _, _, th, fn in plan:
            out = fn()
            runs.setdefault((name, th), []).append(out if isinstance(out, tuple) else
                                                   (out, None, None))  # fmt: skip
        print(f"repeat {r + 1}/{args.repeats} done", flush=True)
    best = {k: max(x[0] for x in v) for k, v in runs.items()}

    # ---- report ----
    rows = []
    for name, group, n, th, _ in plan:
        single = best.get((f"{group} teacher", 1))
        bare = next((best[k] for k in best if k[0].startswith(f"{group} bare")), None)
        sps, runs_here = best[name, th], runs[name, th]
        # the ratio of each repeat comes from one interleaved call: their median and range
        ratios = [x[0] / x[1] for x in runs_here if x[1]]
        if not ratios and name == f"{group} teacher" and bare:
            ratios = [sps / bare]
        phys = max((x[1] for x in runs_here if x[1]), default=bare if ratios else None)
        shares = [x[2] for x in runs_here if x[2] is not None]
        rows.append({
            "name": name, "group": group, "num_envs": n, "threads": th,
            "perf/steps_per_sec": sps, "perf/steps_per_sec_all": [x[0] for x in runs_here],
            "perf/physics_steps_per_sec": phys,
            "perf/ratio_to_physics": float(np.median(ratios)) if ratios else None,
            "perf/ratio_to_physics_range": [min(ratios), max(ratios)] if ratios else None,
            "perf/in_physics_share": float(np.median(shares)) if shares else None,
            "perf/ratio_to_single_env": sps / single if single else None,
        })  # fmt: skip
    mem = mem_skipped = None
    if args.memory_envs:
        mem_id = next((e for e in args.env_ids.split(",") if e.startswith("MimicGo2W")), None)
        if mem_id is not None and mem_id in registered_ids():
            mem = memory_mib(mem_id, args.memory_envs)
        elif mem_id is None:
            mem_skipped = f"--env-ids {args.env_ids!r} has no MimicGo2W id"
        else:
            mem_skipped = f"{mem_id} is not registered"
    print()
    width = max([40] + [len(r["name"]) for r in rows])
    head = f"{'measurement':{width}s} {'thr':>3s} {'steps/s':>8s} {'physics':>8s} {'/phys':>5s}"
    head += f" {'(range)':>11s} {'in-phys':>7s} {'/single':>7s}"
    print(head)
    print("-" * len(head))
    nan = float("nan")
    for row in rows:
        phys, rp, rr, share, rs = (row[k] for k in (
            "perf/physics_steps_per_sec", "perf/ratio_to_physics", "perf/ratio_to_physics_range",
            "perf/in_physics_share", "perf/ratio_to_single_env"))  # fmt: skip
        spread = f"{rr[0]:.2f}-{rr[1]:.2f}" if rr else ""
        print(f"{row['name']:{width}s} {row['threads']:3d} {row['perf/steps_per_sec']:8.0f} "
              f"{phys or nan:8.0f} {rp or nan:5.2f} {spread:>11s} {share or nan:7.2f} "
              f"{rs or nan:7.2f}")  # fmt: skip
    print(f"(steps/s: robot steps, best of {args.repeats}; physics: mujoco bare / rollout of the "
          "same inputs and threads, interleaved with the env's own steps; /phys: median and "
          "range over the repeats of env / physics; in-phys: share of the env's step time "
          f"inside its physics call; /single: against the single MimicEnv teacher row; {cores} "
          "usable cores)")  # fmt: skip
    if mem is not None:
        print(f"memory: {args.memory_envs} randomized Go2-W robots, peak RSS {mem:.0f} MiB")
    elif mem_skipped:
        print(f"memory: skipped: {mem_skipped} (the figure is of randomized Go2-W robots)")
    meta = dataclasses.asdict(args) | {"cpus": cores, "mimicagent": mimic_envs.__version__,
                                       "memory_mib": mem,
                                       "memory_skipped": mem_skipped}  # fmt: skip
    path = save_results("env_throughput", meta, rows)
    labels = [f"{r['name']} ({r['threads']}t)" for r in rows]
    values = [r["perf/steps_per_sec"] for r in rows]
    title = ("robot steps/s of every row, best of the repeats\n(physics: the bare mj_step "
             "rows only; the batched env's rollout limit is in the table)")  # fmt: skip
    plot = save_bar_plot(path.with_suffix(".png"), labels, values, "env steps / s", title)
    print(f"wrote {path}" + (f" and {plot}" if plot else ""))


if __name__ == "__main__":
    main()
