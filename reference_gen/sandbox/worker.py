"""The sandbox's warm worker process: fork a child per job, limit it, reap it (worker side).

Run as a script by :class:`reference_gen.sandbox.Sandbox` (``python -s -P worker.py``: isolated
mode with a fixed hash seed, :data:`reference_gen.sandbox.transport.INTERPRETER_FLAGS`); it
imports numpy once, prepares the restricted environment (:mod:`.restricted`) and probes the OS
isolation (:mod:`.isolation`), then serves jobs read from its stdin. For every job it
``fork()``\\ s a fresh child which applies the isolation (empty root, resource limits, no
capabilities, an unprivileged uid, the seccomp allow-list; no file descriptors but its pipes)
and runs the job (:func:`.jobs.run`: load the program, sample it or call its function). The
worker enforces the wall-clock limit, kills and reaps the child (and its process group), and
relays the child's reply to the parent.

Wire format (:mod:`.framing`; every message ``[8-byte big-endian length][payload]``):

- parent -> worker: ``[8-byte job length][job JSON][data bytes]``. A trajectory-program job
  is ``{"kind": "trajectory", "source", "phases", "wheels", "limits": {...}, "fault"}`` with
  no data; a function job (:meth:`reference_gen.sandbox.Sandbox.run_function`) is
  ``{"kind": "function", "source", "function", "arrays": [{"name", "dtype", "shape",
  "offset", "nbytes"}...], "scalars", "limits", "fault"}`` followed by the arrays' raw
  little-endian float64 / bool bytes; a ``"serve"`` job hands the pipes to one long-lived
  child (:class:`reference_gen.sandbox.isolated_function.IsolatedFunction`).
- worker -> parent: ``[8-byte meta length][meta JSON][child blob]``; the meta says how the
  child ended (exit code, signal, CPU seconds, wall-clock time-out) and the blob is the child's
  reply, ``[8-byte header length][header JSON][array bytes]`` (a function job's reply has no
  array bytes: its value is in the header JSON).

The worker side (this module, :mod:`.jobs`, :mod:`.restricted`, :mod:`.isolation`,
:mod:`.policy`, :mod:`.framing`) imports only the standard library and numpy. Run as a script,
this folder becomes a package of its own (:data:`SCRIPT_PACKAGE`) so that those siblings load
by their paths, without ``reference_gen/__init__`` (MuJoCo) or the caller's side.
"""

from __future__ import annotations

import contextlib
import gc
import json
import math
import os
import resource
import select
import signal
import sys
import time
import types
import warnings
from typing import Any

SCRIPT_PACKAGE = "_mimic_sandbox"
"""The package name the worker's modules get when it runs as ``python -s -P worker.py``."""

if not __package__:  # run as a script: no package context, no script folder on sys.path (-P)
    _package = types.ModuleType(SCRIPT_PACKAGE)
    _package.__path__ = [os.path.dirname(os.path.abspath(__file__))]
    sys.modules[SCRIPT_PACKAGE] = _package
    __package__ = SCRIPT_PACKAGE

from . import framing, isolation, jobs, policy, restricted, serving  # noqa: E402  (after the package)

_CHILD_FD = isolation.WRITE_FD


def _address_space_bytes() -> int:
    try:
        with open("/proc/self/statm", "rb") as f:
            pages = int(f.read().split()[0])
        return pages * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return 0


def _nofile_hard() -> int:
    hard = resource.getrlimit(resource.RLIMIT_NOFILE)[1]
    return hard if 0 < hard < (1 << 24) else (1 << 20)


def _limit_setter(limits: dict[str, Any], memory: bool = True) -> Any:
    """A function setting the child's resource limits (measured now, applied later);
    ``memory=False`` leaves out the address-space limit (not enforced off Linux)."""
    cpu = max(1, math.ceil(float(limits.get("total_cpu_s") or limits["cpu_s"]))) + 1
    settings = [
        (resource.RLIMIT_CORE, 0),
        (resource.RLIMIT_CPU, (cpu, cpu + 1)),
        (resource.RLIMIT_FSIZE, 0),
        (resource.RLIMIT_NOFILE, _CHILD_FD + 1),
        (resource.RLIMIT_NPROC, 0),
    ]
    if memory:
        address_space = _address_space_bytes() + int(limits["memory_bytes"])
        settings.insert(2, (resource.RLIMIT_AS, address_space))

    def apply() -> None:
        for res, value in settings:
            soft, hard = value if isinstance(value, tuple) else (value, value)
            with contextlib.suppress(ValueError, OSError):
                resource.setrlimit(res, (soft, hard))

    return apply


def _probe_isolation(env: restricted.Environment) -> None:
    """Fork one throw-away child that applies the plan and tries ``open`` and ``socket``;
    the plan loses its seccomp layer unless both fail with EPERM there."""
    plan = env.plan
    if not plan.seccomp:
        return
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:
        try:
            os.close(r)
            os.dup2(w, _CHILD_FD)
            isolation.enter_child(plan, env.libc, lambda: None, os.getppid())
            reply = json.dumps(isolation.probe_refusals()).encode()
        except BaseException as exc:
            reply = json.dumps({"error": f"{type(exc).__name__}: {exc}"}).encode()
        with contextlib.suppress(BaseException):
            os.write(_CHILD_FD, reply[:4096])
        os._exit(0)
    os.close(w)
    data = b""
    with contextlib.suppress(OSError):
        ready, _, _ = select.select([r], [], [], 10.0)
        data = os.read(r, 4096) if ready else b""
    os.close(r)
    with contextlib.suppress(OSError):
        os.kill(pid, signal.SIGKILL)
    os.waitpid(pid, 0)
    try:
        result = json.loads(data)
    except ValueError:
        result = {"error": "the probe child sent nothing"}
    if result != {"open": "EPERM", "socket": "EPERM"}:
        plan.seccomp = False
        plan.problems.append(f"seccomp filter did not take ({result})")


def _child_main(
    job: dict[str, Any],
    env: restricted.Environment,
    wfd: int,
    worker_pid: int,
    data: bytes = b"",
    in_fd: int | None = None,
) -> None:
    """Body of the forked child; never returns."""
    exit_ = os._exit
    try:
        devnull = os.open(os.devnull, os.O_RDWR)
        for fd in (0, 1, 2):
            os.dup2(devnull, fd)
        if in_fd is not None:
            os.dup2(in_fd, isolation.READ_FD)
        if wfd != _CHILD_FD:
            os.dup2(wfd, _CHILD_FD)
        keep = env.plan.root_fd
        top = max(1 << 16, _nofile_hard())
        if keep is None or keep <= _CHILD_FD:
            os.closerange(_CHILD_FD + 1, top)
        else:
            os.closerange(_CHILD_FD + 1, keep)
            os.closerange(keep + 1, top)
        apply_limits = _limit_setter(job["limits"], env.plan.memory_limit)
        try:
            isolation.enter_child(env.plan, env.libc, apply_limits, worker_pid)
        except BaseException:
            exit_(isolation.EXIT_ISOLATION_FAILED)
        warnings.simplefilter("ignore")  # numpy's RuntimeWarnings: results are checked anyway
        fault = job.get("fault")  # test hooks: simulate a crash of the child
        if fault == "segv":
            os.kill(os.getpid(), signal.SIGSEGV)
        elif fault == "exit":
            exit_(3)
        kind = job.get("kind")
        if kind != "unguarded":  # test-only kind: full Python, the OS layer alone
            restricted.neutralize()
        try:
            if kind == "serve":
                serving.serve(job, env, _CHILD_FD)
            if kind == "unguarded":
                header, blobs = jobs.run_unguarded(job, env), []
            else:  # "trajectory" or "function": one path
                header, blobs = jobs.run(job, env, data)
        except BaseException as exc:  # anything left is a sandbox failure
            restricted.disarm()
            limits = job["limits"]
            if isinstance(exc, MemoryError):
                message = policy.memory_limit_message(limits["memory_bytes"], advice=False)
                error = jobs.error("memory", message)
            elif isinstance(exc, restricted.CpuTimeLimit):
                error = jobs.error(
                    "timeout", policy.cpu_limit_message(limits["cpu_s"], advice=False)
                )
            else:
                message = f"the sandbox child failed: {type(exc).__name__}: {exc}"
                error = jobs.error("sandbox", message)
            header, blobs = {"ok": False, "error": error}, []
        framing.write_all(_CHILD_FD, framing.frame(framing.with_arrays(header, b"".join(blobs))))
        exit_(0)
    except BaseException:
        exit_(70)


# --------------------------------------------------------------------------- worker side


def _kill_group(pid: int) -> None:
    """SIGKILL the job's process group (its leader ``pid`` is not reaped yet, so the id is
    still ours)."""
    with contextlib.suppress(OSError):
        os.killpg(pid, signal.SIGKILL)


def _reap(pid: int, deadline: float) -> tuple[int, Any]:
    """Wait for child ``pid``, killing it once ``deadline`` (perf_counter) has passed; then
    kill what is left of its process group."""
    status, usage = _wait(pid, deadline)
    _kill_group(pid)
    return status, usage


def _wait(pid: int, deadline: float) -> tuple[int, Any]:
    killed = False
    while True:
        wpid, status, usage = os.wait4(pid, 0 if killed else os.WNOHANG)
        if wpid == pid:
            return status, usage
        if time.perf_counter() > deadline:
            _kill_group(pid)
            killed = True
        else:
            time.sleep(0.0002)


def _run_job(
    job: dict[str, Any], env: restricted.Environment, data: bytes = b""
) -> tuple[bytes, int | None]:
    """Run one job in a forked child.

    Returns the reply for the parent and, when the child sent a complete reply and may still be
    exiting, its pid (the caller reaps it with :func:`_reap` after answering the parent).
    """
    wall_s = float(job["limits"]["wall_s"])
    if job.get("kind") == "function":
        max_reply = policy.FUNCTION_REPLY_CAP
    else:
        max_reply = policy.trajectory_reply_cap(len(job.get("phases", ())))
    meta: dict[str, Any] = {
        "exit": None,
        "signal": None,
        "wall_timeout": False,
        "too_big": False,
        "cpu_s": 0.0,
    }
    r, w = os.pipe()
    worker_pid = os.getpid()
    t0 = time.perf_counter()
    try:
        pid = os.fork()
    except OSError as exc:
        os.close(r)
        os.close(w)
        meta["fork_error"] = f"{type(exc).__name__}: {exc}"
        return framing.frame(framing.frame(json.dumps(meta).encode())), None
    if pid == 0:  # child
        try:
            os.close(r)
            _child_main(job, env, w, worker_pid, data)
        finally:
            os._exit(70)
    os.close(w)
    with contextlib.suppress(OSError):
        os.setpgid(pid, pid)  # also done by the child: no race with the kill at job end
    meta["fork_ms"] = (time.perf_counter() - t0) * 1e3
    deadline = t0 + wall_s
    buf = bytearray()
    expected: int | None = None
    try:
        while True:
            remaining = deadline - time.perf_counter()
            if remaining <= 0:
                meta["wall_timeout"] = True
                break
            ready, _, _ = select.select([r], [], [], remaining)
            if not ready:
                continue
            data = os.read(r, 1 << 20)
            if not data:
                break
            buf += data
            if expected is None and len(buf) >= 8:
                expected = framing.length(buf)
                if expected > max_reply:
                    meta["too_big"] = True
                    break
            if expected is not None and len(buf) >= 8 + expected:
                break  # complete: answer now, reap afterwards
    finally:
        os.close(r)
    if expected is not None and len(buf) == 8 + expected:
        meta["child_ms"] = (time.perf_counter() - t0) * 1e3
        return framing.frame(framing.frame(json.dumps(meta).encode()) + bytes(buf[8:])), pid
    if meta["wall_timeout"] or meta["too_big"]:
        _kill_group(pid)
    status, usage = _reap(pid, deadline)
    meta["child_ms"] = (time.perf_counter() - t0) * 1e3
    meta["cpu_s"] = usage.ru_utime + usage.ru_stime
    meta["maxrss_kb"] = usage.ru_maxrss
    if os.WIFSIGNALED(status):
        meta["signal"] = os.WTERMSIG(status)
    elif os.WIFEXITED(status):
        meta["exit"] = os.WEXITSTATUS(status)
    return framing.frame(framing.frame(json.dumps(meta).encode())), None


def _serve(job: dict[str, Any], env: restricted.Environment, in_fd: int, out_fd: int) -> None:
    """Hand the caller's pipes to one long-lived isolated child that loads the program and
    answers calls of one function
    (:class:`reference_gen.sandbox.isolated_function.IsolatedFunction`);
    wait until it exits (the caller closed its pipe, or killed this worker: pdeathsig)."""
    pid = os.fork()
    if pid == 0:
        try:
            _child_main(job, env, out_fd, os.getppid(), in_fd=in_fd)
        finally:
            os._exit(70)
    with contextlib.suppress(OSError):
        os.setpgid(pid, pid)
    os.close(in_fd)
    os.close(out_fd)
    with contextlib.suppress(ChildProcessError):
        os.waitpid(pid, 0)
    _kill_group(pid)


def main() -> None:
    """Serve jobs from stdin until it closes."""
    in_fd = os.dup(0)
    out_fd = os.dup(1)
    devnull = os.open(os.devnull, os.O_RDWR)
    os.dup2(devnull, 0)
    os.dup2(devnull, 1)
    os.close(devnull)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    env = restricted.Environment()
    env.allow_unguarded = "--allow-unguarded" in sys.argv
    if "--no-os-layer" in sys.argv:  # benchmark baseline only: no namespaces, uid or seccomp
        env.plan = isolation.IsolationPlan(
            prctl=isolation.has_prctl(env.libc), problems=["OS layer off (benchmark baseline)"]
        )
    else:
        env.plan = isolation.prepare_worker(seccomp="--no-seccomp" not in sys.argv, libc=env.libc)
        _probe_isolation(env)
    gc.collect()
    gc.freeze()
    greeting = {"ready": True, "isolation": env.plan.to_json()}
    framing.write_all(out_fd, framing.frame(json.dumps(greeting).encode()))
    while True:
        head = framing.read_exact(in_fd, 8)
        if head is None:
            return
        payload = framing.read_exact(in_fd, framing.length(head))
        if payload is None:
            return
        pending: int | None = None
        try:
            job, data = framing.split(payload)
            if job.get("kind") == "serve":
                _serve(job, env, in_fd, out_fd)
                return
            reply, pending = _run_job(job, env, data)
        except Exception as exc:
            meta = {"worker_error": f"{type(exc).__name__}: {exc}"}
            reply = framing.frame(framing.frame(json.dumps(meta).encode()))
        framing.write_all(out_fd, reply)
        if pending is not None:
            _reap(pending, time.perf_counter() + 1.0)


if __name__ == "__main__":
    main()
