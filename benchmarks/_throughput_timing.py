"""The timing loops of ``benchmarks/env_throughput.py``: each steps one kind of env (a single
``gym.make`` env, bare ``mj_step``, ``AsyncVectorEnv``, the batched env, MuJoCo's rollout) over
the same actions and returns a :class:`Timing`; measurement only, no printing."""

from __future__ import annotations

import subprocess
import sys
import time
from typing import Any, NamedTuple

import gymnasium as gym
import mujoco
import numpy as np
from mujoco import rollout


class Timing(NamedTuple):
    """One timed run of a measurement."""

    steps_per_sec: float
    physics_steps_per_sec: float | None = None
    in_physics_share: float | None = None
    steps_per_episode: float | None = None
    """Mean length (robot steps) of the episodes that ended in the run, an unfinished last
    episode left out (None: none ended, or not counted)."""


class EpisodeLengths:
    """The lengths of the completed episodes of ``num_envs`` robots stepped together (a
    same-step autoreset env): each robot's steps since its last ending, added to the total
    when it ends again (the steps of an episode still running at the end count nowhere)."""

    def __init__(self, num_envs: int = 1) -> None:
        self._running = np.zeros(num_envs, dtype=np.int64)
        self.steps = 0
        self.ended = 0

    def add(self, done: Any) -> None:
        """One step of every robot; ``done``: which of them ended their episode with it."""
        done = np.asarray(done, dtype=bool).reshape(self._running.shape)
        self._running += 1
        self.steps += int(self._running[done].sum())
        self.ended += int(np.count_nonzero(done))
        self._running[done] = 0

    def mean(self) -> float | None:
        """Mean steps per completed episode (None: none completed)."""
        return self.steps / self.ended if self.ended else None


def _actions(space: gym.spaces.Box, policy: str, shape: tuple[int, ...], seed: int) -> np.ndarray:
    if policy == "zero":
        return np.zeros((*shape, *space.shape), dtype=np.float32)
    rng = np.random.default_rng(seed)
    return rng.uniform(space.low, space.high, size=(*shape, *space.shape)).astype(np.float32)


def time_env(env: gym.Env, actions: np.ndarray, seed: int) -> Timing:
    """Steps per second of ``env.step`` over ``actions`` (resets included), and the mean
    steps per episode."""
    env.reset(seed=seed)
    for a in actions[:50]:  # warm-up
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    env.reset(seed=seed)
    ended = completed_steps = running = 0  # plain ints: the loop is timed
    t0 = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        running += 1
        if term or trunc:
            ended, completed_steps, running = ended + 1, completed_steps + running, 0
            env.reset()
    sps = len(actions) / (time.perf_counter() - t0)
    return Timing(sps, steps_per_episode=completed_steps / ended if ended else None)


def time_bare(env: gym.Env, actions: np.ndarray, seed: int) -> Timing:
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
    return Timing(len(record) / (time.perf_counter() - t0))


def time_async(make: Any, num_envs: int, actions: np.ndarray, seed: int) -> Timing:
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
        return Timing(num_envs * len(actions) / (time.perf_counter() - t0))
    finally:
        venv.close()


def time_batched(venv: Any, actions: np.ndarray, seed: int, chunk: int = 4) -> Timing:
    """Steps/s of the batched env, steps/s of its physics alone, the share of the env's step
    time spent inside its own physics call and the mean steps per episode, over ``actions``
    (K, N, na).

    The physics limit replays, through a rollout pool with the env's thread count, the states,
    controls and warm starts that each of the env's steps handed to the physics. A first pass
    records them (episodes are deterministic given the seed and actions); the timed pass then
    alternates ``chunk`` env steps with the replay of those same steps, so that both see the
    same load on a shared machine. The share is measured inside the timed env steps
    themselves (time in ``backend.step`` over time in ``venv.step``): unlike the replay ratio
    it does not depend on the load changing between two timings. The episodes are counted in
    the recording pass (the same episodes as the timed one), outside the timed loop."""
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
    lengths = EpisodeLengths(actions.shape[1])
    try:
        venv.reset(seed=seed)
        for a in actions:
            _, _, term, trunc, _ = venv.step(a)
            lengths.add(term | trunc)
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
    return Timing(steps / env_time, steps / phys_time, in_physics[0] / env_time,
                  lengths.mean())  # fmt: skip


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


def repeat_ratios(runs: list[Timing], bare: list[Timing] | None = None) -> list[float]:
    """Env / physics of each repeat: from the run itself (one interleaved call), or, given the
    bare mj_step runs of the same repeats (``bare``), repeat r of the env over repeat r of
    the bare physics; empty when neither gives one."""
    ratios = [t.steps_per_sec / t.physics_steps_per_sec for t in runs if t.physics_steps_per_sec]
    if ratios or not bare:
        return ratios
    return [t.steps_per_sec / b.steps_per_sec for t, b in zip(runs, bare, strict=True)]
