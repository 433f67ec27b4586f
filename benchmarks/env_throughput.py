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
the reference trots away, so resets are part of the measurement; the table's ``steps/ep``
column (``steps_per_episode`` in the JSON) gives the mean length, in robot steps, of the
episodes that ended in each measurement (an episode still running at its end left out).
Ant-v5 gets random actions.

A default id of ``--env-ids`` that is not registered falls back to a synthetic trot, labelled
``(synthetic trot)``; any other unregistered id is refused. A bad flag is one ``error:`` line,
exit status 2, before anything is measured. The synthetic references go to a temporary folder,
removed at the end.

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
import difflib
import functools
import os
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from _common import (
    UsageError,
    check_counts,
    check_thread_count,
    int_list,
    parse_args,
    refuse,
    save_bar_plot,
    save_results,
)
from _throughput_timing import (
    Timing,
    _actions,
    _physics_only,
    _time_steps,
    memory_mib,
    repeat_ratios,
    time_async,
    time_bare,
    time_batched,
    time_env,
)

import mimic_envs
from mimic_envs.envs import registered_ids
from mimic_envs.envs.physics import usable_cores
from mimic_envs.envs.synthetic import trot_reference
from mimic_envs.references import write_npz_atomic


@dataclass
class Args:
    env_ids: str = "MimicGo2-Trot-v0,MimicGo2W-Trot-v0"
    """Comma-separated Mimic ids (one of these defaults, when not registered, falls back to a
    synthetic trot; any other id must be registered)."""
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
    """Copies of the peer in ``gym.make_vec`` (0 skips it)."""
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
BACKENDS = ("mujoco", "warp")
"""Valid ``--backend`` values."""
FALLBACK_IDS = tuple(Args.env_ids.split(","))
"""The ids that fall back to a synthetic trot when not registered (the defaults)."""
SYNTHETIC = " (synthetic trot)"
"""Appended to the label of an id measured on a synthetic trot."""


@dataclass(frozen=True)
class Checked:
    """The flags of a run, parsed and checked (:func:`check_args`)."""

    env_ids: list[str]
    thread_counts: list[int]
    num_envs: list[int]
    warp_num_envs: list[int]


def _thread_counts(text: str) -> list[int]:
    """The sorted thread counts of ``--threads`` ("all": every usable core)."""
    cores = usable_cores()
    counts = set()
    for item in (t.strip() for t in text.split(",") if t.strip()):
        if item != "all" and not item.lstrip("-").isdigit():
            raise UsageError(f"--threads takes integers or 'all', e.g. 1,all; got {item!r}")
        counts.add(cores if item == "all" else int(item))
    for th in counts:
        check_thread_count("--threads", th)
    return sorted(counts)


def _check_env_id(env_id: str) -> None:
    """Refuse an id that is neither registered nor a default (which falls back)."""
    known = registered_ids()
    if env_id in known or env_id in FALLBACK_IDS:
        return
    close = difflib.get_close_matches(env_id, known, n=1)
    hint = f"; did you mean {close[0]}?" if close else f" (registered: {', '.join(known)})"
    raise UsageError(f"--env-ids: {env_id} is not a registered Mimic id{hint}")


def check_args(args: Args) -> Checked:
    """Parse and check every flag before anything is measured.

    Raises:
        UsageError: an unknown policy, backend, env id or peer, a count below 1 (below 0 for
            the ones where 0 skips), a thread count outside 1 .. the usable cores, or a
            malformed list.
    """
    if args.policy not in POLICIES:
        raise UsageError(f"--policy {args.policy!r}: pass one of {', '.join(POLICIES)}")
    if args.backend not in BACKENDS:
        raise UsageError(f"--backend {args.backend!r}: pass one of {', '.join(BACKENDS)}")
    check_counts(("--steps", args.steps), ("--repeats", args.repeats),
                 ("--batched-steps-min", args.batched_steps_min),
                 ("--warp-steps", args.warp_steps))  # fmt: skip
    check_counts(("--async-envs", args.async_envs), ("--peer-envs", args.peer_envs),
                 ("--memory-envs", args.memory_envs), minimum=0)  # fmt: skip
    num_envs = int_list("--num-envs-list", args.num_envs_list)
    warp_num_envs = int_list("--warp-num-envs", args.warp_num_envs)
    check_counts(*(("--num-envs-list", n) for n in num_envs),
                 *(("--warp-num-envs", n) for n in warp_num_envs))  # fmt: skip
    env_ids = [e.strip() for e in args.env_ids.split(",") if e.strip()]
    for env_id in env_ids:
        _check_env_id(env_id)
    if args.peer:
        try:
            gym.spec(args.peer)
        except gym.error.Error as exc:
            raise UsageError(f"--peer {args.peer!r}: {exc}") from None
    return Checked(env_ids, _thread_counts(args.threads), num_envs, warp_num_envs)


def _fallback(env_id: str, folder: Path) -> tuple[str, dict[str, Any], str]:
    """(id, kwargs, label) to make ``env_id``; a synthetic trot, labelled so, when that id
    is a default (:data:`FALLBACK_IDS`) but not registered."""
    if env_id in registered_ids():
        return env_id, {}, env_id
    robot = "go2w" if env_id.startswith("MimicGo2W") else "go2"
    path = write_npz_atomic(trot_reference(robot), folder / f"{robot}_trot.npz", overwrite=True)
    print(f"note: {env_id} is not registered; using a synthetic trot ({path})")
    make_id = f"Mimic{'Go2W' if robot == 'go2w' else 'Go2'}-Custom-v0"
    return make_id, {"reference": str(path)}, env_id + SYNTHETIC


# ---------------------------------------------------------------------------- single env


# --------------------------------------------------------------------------- batched env


def warp_section(args: Args, checked: Checked, tmp: Path) -> None:
    """The MuJoCo Warp backend beside the CPU backend (see the module docstring)."""
    import torch

    device = args.warp_device or ("cuda:0" if torch.cuda.is_available() else "cpu")
    cuda = device.startswith("cuda")
    default_ns = "1024,4096,16384,32768" if cuda else "4,16"
    ns = checked.warp_num_envs or int_list("--warp-num-envs", default_ns)
    sync = torch.cuda.synchronize if cuda else (lambda: None)
    rows, build_s = [], None
    for env_id in checked.env_ids:
        make_id, kwargs, label = _fallback(env_id, tmp)
        for n in ns:
            row: dict[str, Any] = {"name": f"{label} N={n}", "num_envs": n, "device": device,
                                   "synthetic_trot": label != env_id}  # fmt: skip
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
            print(warp_row_line(row), flush=True)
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


def warp_row_line(row: dict[str, Any]) -> str:
    """One measured Warp row as a line of progress, e.g. ``MimicGo2-Trot-v0 N=4 (cpu): warp
    env 812, warp physics 1,020, cpu env 3,410 robot steps/s``."""
    line = (f"{row['name']} ({row['device']}): warp env "
            f"{row['perf/warp_env_steps_per_sec']:,.0f}, warp physics "
            f"{row['perf/warp_physics_steps_per_sec']:,.0f}, cpu env "
            f"{row['perf/cpu_env_steps_per_sec']:,.0f} robot steps/s")  # fmt: skip
    if "gpu_memory_used_mib" in row:
        line += f", GPU memory in use {row['gpu_memory_used_mib']:,.0f} MiB"
    return line


def main() -> int:
    args = parse_args(Args, __doc__)
    try:
        checked = check_args(args)
    except UsageError as exc:
        return refuse(exc)
    os.environ.setdefault("MUJOCO_GL", "egl")
    with tempfile.TemporaryDirectory(prefix="env_throughput_") as tmp:
        if args.backend == "warp":
            warp_section(args, checked, Path(tmp))
        else:
            measure(args, checked, Path(tmp))
    return 0


def measure(args: Args, checked: Checked, tmp: Path) -> None:
    """The CPU measurements of the module docstring: run, print and save them."""
    cores = usable_cores()
    thread_counts, ns = checked.thread_counts, checked.num_envs

    # ---- build every measurement as (name, group, N, threads, function) ----
    plan: list[tuple[str, str, int, int, Any]] = []
    bare_of: dict[str, str] = {}  # group -> its bare mj_step measurement
    for env_id in checked.env_ids:
        make_id, kwargs, label = _fallback(env_id, tmp)
        envs = {m: gym.make(make_id, obs_mode=m, **kwargs) for m in ("teacher", "student")}
        space = envs["teacher"].action_space
        acts = _actions(space, args.policy, (args.steps,), args.seed)
        frame_skip = envs["teacher"].unwrapped.frame_skip
        bare_of[label] = f"{label} bare mj_step x{frame_skip}"
        plan.append((bare_of[label], label, 1, 1,
                     functools.partial(time_bare, envs["teacher"], acts, args.seed)))  # fmt: skip
        for mode, env in envs.items():
            plan.append((f"{label} {mode}", label, 1, 1,
                         functools.partial(time_env, env, acts, args.seed)))  # fmt: skip
        for n in ns:
            k = max(3, args.batched_steps_min, 4 * args.steps // n)
            batch_acts = _actions(space, args.policy, (k, n), args.seed)
            for th in thread_counts:
                venv = gym.make_vec(make_id, num_envs=n, num_threads=min(th, cores), **kwargs)
                timer = functools.partial(time_batched, venv, batch_acts, args.seed)
                plan.append((f"{label} batched N={n}", label, n, th, timer))
        if args.async_envs:
            make = functools.partial(gym.make, make_id, obs_mode="teacher", **kwargs)
            timer = functools.partial(time_async, make, args.async_envs, acts, args.seed)
            plan.append((f"{label} teacher AsyncVectorEnv N={args.async_envs} procs", label,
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

            def time_peer(pv: Any = pv, pacts: np.ndarray = pacts) -> Timing:
                pv.reset(seed=args.seed)
                t0 = time.perf_counter()
                for a in pacts:
                    pv.step(a)
                return Timing(pacts.shape[0] * pacts.shape[1] / (time.perf_counter() - t0))

            plan.append((f"{args.peer} gym.make_vec N={args.peer_envs}", args.peer,
                         args.peer_envs, 1, time_peer))  # fmt: skip

    runs: dict[tuple[str, int], list[Timing]] = {}
    for r in range(args.repeats):
        for name, _, _, th, fn in plan:
            runs.setdefault((name, th), []).append(fn())
        print(f"repeat {r + 1}/{args.repeats} done", flush=True)
    best = {k: max(t.steps_per_sec for t in v) for k, v in runs.items()}

    # ---- report ----
    rows = []
    for name, group, n, th, _ in plan:
        single = best.get((f"{group} teacher", 1))
        bare_runs = runs.get((bare_of.get(group, ""), 1))
        sps, runs_here = best[name, th], runs[name, th]
        ratios = repeat_ratios(runs_here, bare_runs if name == f"{group} teacher" else None)
        bare = best[bare_of[group], 1] if group in bare_of else None
        phys = max((t.physics_steps_per_sec for t in runs_here if t.physics_steps_per_sec),
                   default=bare if ratios else None)  # fmt: skip
        shares = [t.in_physics_share for t in runs_here if t.in_physics_share is not None]
        per_episode = [t.steps_per_episode for t in runs_here if t.steps_per_episode]
        rows.append({
            "name": name, "group": group, "num_envs": n, "threads": th,
            "synthetic_trot": group.endswith(SYNTHETIC),
            "perf/steps_per_sec": sps,
            "perf/steps_per_sec_all": [t.steps_per_sec for t in runs_here],
            "perf/physics_steps_per_sec": phys,
            "perf/ratio_to_physics": float(np.median(ratios)) if ratios else None,
            "perf/ratio_to_physics_range": [min(ratios), max(ratios)] if ratios else None,
            "perf/in_physics_share": float(np.median(shares)) if shares else None,
            "perf/ratio_to_single_env": sps / single if single else None,
            "steps_per_episode": float(np.median(per_episode)) if per_episode else None,
        })  # fmt: skip
    mem = mem_skipped = None
    if args.memory_envs:
        mem_id = next((e for e in checked.env_ids if e.startswith("MimicGo2W")), None)
        if mem_id is not None and mem_id in registered_ids():
            mem = memory_mib(mem_id, args.memory_envs)
        elif mem_id is None:
            mem_skipped = f"--env-ids {args.env_ids!r} has no MimicGo2W id"
        else:
            mem_skipped = f"{mem_id} is not registered"
    print()
    width = max([40] + [len(r["name"]) for r in rows])
    head = f"{'measurement':{width}s} {'thr':>3s} {'steps/s':>8s} {'physics':>8s} {'/phys':>5s}"
    head += f" {'(range)':>11s} {'in-phys':>7s} {'/single':>7s} {'steps/ep':>8s}"
    print(head)
    print("-" * len(head))
    nan = float("nan")
    for row in rows:
        phys, rp, rr, share, rs, spe = (row[k] for k in (
            "perf/physics_steps_per_sec", "perf/ratio_to_physics", "perf/ratio_to_physics_range",
            "perf/in_physics_share", "perf/ratio_to_single_env", "steps_per_episode"))  # fmt: skip
        spread = f"{rr[0]:.2f}-{rr[1]:.2f}" if rr else ""
        print(f"{row['name']:{width}s} {row['threads']:3d} {row['perf/steps_per_sec']:8.0f} "
              f"{phys or nan:8.0f} {rp or nan:5.2f} {spread:>11s} {share or nan:7.2f} "
              f"{rs or nan:7.2f} {spe or nan:8.1f}")  # fmt: skip
    print(f"(steps/s: robot steps, best of {args.repeats}; physics: mujoco bare / rollout of the "
          "same inputs and threads, interleaved with the env's own steps; /phys: median and "
          "range over the repeats of env / physics; in-phys: share of the env's step time "
          "inside its physics call; /single: against the single MimicEnv teacher row; steps/ep: "
          "mean length in robot steps of the episodes that ended, an unfinished last one left "
          f"out (nan: not counted or none ended); {cores} usable cores)")  # fmt: skip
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
    plot = save_bar_plot(path.with_suffix(".png"), labels, values, "robot steps/s", title)
    print(f"wrote {path}" + (f" and {plot}" if plot else ""))


if __name__ == "__main__":
    sys.exit(main())
