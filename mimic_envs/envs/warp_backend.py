"""`WarpBackend`: N robots on MuJoCo Warp (GPU, or Warp's CPU device), arrays as torch tensors.

The second physics backend behind :class:`~mimic_envs.envs.physics.PhysicsBackend`. All N
robots are the ``nworld`` worlds of one ``mujoco_warp`` model / data pair
(``put_model`` / ``put_data(nworld=N)``); a control step's k substeps are k ``mujoco_warp.step``
calls, captured once per k as a CUDA graph on a CUDA device (then one ``wp.capture_launch`` per
control step) and launched plainly on the CPU device. ``qpos``, ``qvel``, ``time`` and the
sensor-derived arrays (end-effector contacts, fall contacts, actuator forces: the sensors of
:func:`~mimic_envs.envs.physics.compile_with_sensors`, read exactly as the CPU backend reads
them) are torch tensors sharing memory with the Warp arrays (``warp.to_torch``: no copies), on
the same device, in MuJoCo Warp's float32.

Per-robot randomization: every robot keeps a host ``MjModel`` copy (``models``, which the env
core randomizes at reset exactly as for the CPU backend); the randomized fields
(friction, masses and inertias, PD gains, torque limits) are batched model fields of
``put_model(..., batch_sizes=...)`` with one row per robot, and :meth:`forward` writes a reset
robot's row from its host model.

Install with ``pip install "mimicagent[gpu]"``. Warp compiles its kernels on first use (about
a minute on a CPU, per device) into the user cache folder (:func:`kernel_cache_dir`); later
processes load them from there.
"""

from __future__ import annotations

import copy
import logging
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

GPU_EXTRA = 'pip install "mimicagent[gpu]"'
"""The install line named when MuJoCo Warp is missing."""

RANDOMIZED_FIELDS: tuple[str, ...] = (
    "geom_friction",
    "body_mass",
    "body_inertia",
    "actuator_gainprm",
    "actuator_biasprm",
    "actuator_forcerange",
)
"""Model fields that domain randomization writes (batched per robot on the device)."""

_MARKER = "mimic_compiled_{}"


class MissingGpuExtra(ImportError):
    """``backend="warp"`` was asked for but ``mujoco_warp`` / ``warp`` cannot be imported."""


def kernel_cache_dir() -> Path:
    """Warp's kernel cache: ``$MIMIC_WARP_CACHE``, else ``$XDG_CACHE_HOME/mimic_agent/warp``
    (``~/.cache/mimic_agent/warp``)."""
    env = os.environ.get("MIMIC_WARP_CACHE")
    if env:
        return Path(env).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or "~/.cache"
    return Path(base).expanduser() / "mimic_agent" / "warp"


def import_warp() -> tuple[Any, Any]:
    """``(warp, mujoco_warp)``, Warp initialized with its kernel cache in
    :func:`kernel_cache_dir`; :class:`MissingGpuExtra` (one line naming the extra) if absent."""
    try:
        import warp as wp

        if wp.config.kernel_cache_dir is None:  # Warp not initialized, nor configured by the user
            wp.config.kernel_cache_dir = str(kernel_cache_dir())
            wp.config.log_level = logging.WARNING  # not one line per kernel module loaded
        wp.init()  # once per process; later calls do nothing
        import mujoco_warp as mjw
    except ImportError as exc:
        raise MissingGpuExtra(
            f'backend="warp" needs MuJoCo Warp ({exc.name or exc} is not installed): {GPU_EXTRA}'
        ) from None
    return wp, mjw


class WarpBackend:
    """N robots as the worlds of one MuJoCo Warp model (see the module docstring).

    Args:
        model: the robot's model with sensors (:func:`compile_with_sensors`).
        sensor_start: index of the first added sensor in ``sensordata``.
        num_envs: N (MuJoCo Warp's ``nworld``).
        device: Warp / torch device, ``"cpu"`` or ``"cuda:0"``.
        per_robot_models: batch the randomized model fields per robot (needed for per-robot
            randomization; otherwise every world shares one row).
        nconmax: contacts allocated per world (MuJoCo Warp's ``nconmax``).
        njmax: constraint rows allocated per world.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        sensor_start: int,
        num_envs: int,
        device: str = "cpu",
        per_robot_models: bool = False,
        nconmax: int = 32,
        njmax: int = 160,
    ) -> None:
        wp, mjw = import_warp()
        import torch

        self._wp, self._mjw = wp, mjw
        self.num_envs = n = num_envs
        self.device_name = device
        self._wp_device = wp.get_device(device)
        self.models = [copy.copy(model) for _ in range(n)] if per_robot_models else [model] * n
        self._model = model
        self._per_robot = per_robot_models
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        batch = dict.fromkeys(RANDOMIZED_FIELDS, n) if per_robot_models else None
        with wp.ScopedDevice(self._wp_device):
            self.m = mjw.put_model(model, batch_sizes=batch)
            self.d = mjw.put_data(model, data, nworld=n, nconmax=nconmax, njmax=njmax)
        to_torch = wp.to_torch
        d = self.d
        self.qpos = to_torch(d.qpos)
        self.qvel = to_torch(d.qvel)
        self.time = to_torch(d.time)
        self.ctrl_buffer = to_torch(d.ctrl)
        self.sensordata = to_torch(d.sensordata)
        self.warmstart = to_torch(d.qacc_warmstart)
        self._overflow = to_torch(d.overflow)  # per world, OR-ed by MuJoCo Warp's kernels
        self.overflowed = torch.zeros(n, dtype=torch.bool, device=self.qpos.device)
        """(N,) bool: the robot's contact or constraint buffers overflowed at some step (that
        step counted as a failed simulation)."""
        self._fields = {f: to_torch(getattr(self.m, f)) for f in RANDOMIZED_FIELDS}
        self.device = self.qpos.device
        nu, ns = model.nu, model.nsensordata
        s0 = sensor_start
        self._contact = slice(s0, s0 + 4)
        self._fall = slice(s0 + 4, ns - nu)
        self._force = slice(ns - nu, ns)
        self._graphs: dict[int, Any] = {}
        self._use_graph = self._wp_device.is_cuda
        self._used = False

    # the arrays the terms read
    @property
    def contacts(self) -> Any:
        """(N, 4) end-effector ground contacts (0/1), float32."""
        return self.sensordata[:, self._contact].clamp(max=1.0)

    @property
    def fell(self) -> Any:
        """(N,) bool: a fall geom touches the ground."""
        return self.sensordata[:, self._fall].sum(dim=1) > 0

    @property
    def actuator_force(self) -> Any:
        """(N, nu) actuator forces of the last substep."""
        return self.sensordata[:, self._force]

    # ---------------------------------------------------------------------------- stepping
    def _first_use(self, run: Callable[[], None]) -> None:
        """``run()``; the first time, say that Warp compiles (or loads) its kernels and how
        long that took."""
        if self._used:
            run()
            return
        t0 = time.perf_counter()
        _announce_compile(self.device_name)
        run()
        self._wp.synchronize_device(self._wp_device)
        _compiled(self.device_name, time.perf_counter() - t0)
        self._used = True

    def _substeps(self, nstep: int) -> None:
        for _ in range(nstep):
            self._mjw.step(self.m, self.d)

    def _run_on_device(self, run: Callable[[], None]) -> None:
        """``run()`` (Warp launches) ordered after the torch work queued before it and before
        the torch work queued after it: on CUDA, torch and Warp use different streams."""
        wp = self._wp
        with wp.ScopedDevice(self._wp_device):
            if not self._wp_device.is_cuda:
                run()
                return
            import torch

            torch.cuda.current_stream(self.device).synchronize()
            run()
            wp.synchronize_stream(wp.get_stream(self._wp_device))

    def _launch(self, nstep: int) -> None:
        if not self._use_graph:
            self._substeps(nstep)
            return
        wp = self._wp
        graph = self._graphs.get(nstep)
        if graph is None:
            self._substeps(nstep)  # compile / load every kernel before capturing
            with wp.ScopedCapture() as capture:
                self._substeps(nstep)
            self._graphs[nstep] = capture.graph
            return
        wp.capture_launch(graph)

    def step(self, ctrl: Any, nstep: int) -> Any:
        """Simulate ``nstep`` substeps of every robot with controls ``ctrl`` (N, nu) (numpy or
        torch); returns a (N,) bool tensor of robots whose simulation failed: a non-finite
        state (then zeroed, for the caller to reset) or an overflow of the contact /
        constraint buffers (``nconmax`` / ``njmax``: contacts were dropped)."""
        import torch

        self.ctrl_buffer.copy_(torch.as_tensor(ctrl), non_blocking=True)
        self._first_use(lambda: self._run_on_device(lambda: self._launch(nstep)))
        ok = torch.isfinite(self.qpos).all(dim=1) & torch.isfinite(self.qvel).all(dim=1)
        over = self._overflow != 0
        self.overflowed |= over
        self._overflow.zero_()
        # nothing is read from the host here: the zeroing is masked, not branched on
        for x in (self.qpos, self.qvel, self.warmstart, self.sensordata):
            x.masked_fill_(~ok[:, None], 0.0)
        return ~ok | over

    def forward(self, rows: Any, ctrl: Any) -> None:
        """After a reset of robots ``rows``: write their randomized model rows and their
        controls ``ctrl`` (len(rows), nu) to the device, recompute their sensors at the current
        state and clear their warm start. The other robots keep their sensors of the last
        substep."""
        import torch

        idx = torch.as_tensor(np.asarray(rows, dtype=np.int64), device=self.device)
        self.ctrl_buffer[idx] = torch.as_tensor(ctrl, dtype=self.ctrl_buffer.dtype,
                                                device=self.device)  # fmt: skip
        if self._per_robot:
            for name, dst in self._fields.items():
                host = np.stack([getattr(self.models[i], name) for i in np.asarray(rows)])
                dst[idx] = torch.as_tensor(host, dtype=dst.dtype, device=self.device)
        keep = self.sensordata.clone()

        self._first_use(lambda: self._run_on_device(lambda: self._mjw.forward(self.m, self.d)))
        fresh = self.sensordata[idx]
        self.sensordata.copy_(keep)
        self.sensordata[idx] = fresh
        self.warmstart[idx] = 0.0

    def sync_data(self, row: int, data: mujoco.MjData, ctrl: np.ndarray) -> None:
        """Write robot ``row``'s state into a host ``data`` and recompute it there
        (``mj_forward``), keeping the device's actuator forces of the last substep."""
        m = self.models[row]
        mujoco.mj_resetData(m, data)
        data.time = float(self.time[row])
        data.qpos[:] = self.qpos[row].cpu().numpy()
        data.qvel[:] = self.qvel[row].cpu().numpy()
        data.ctrl[:] = ctrl
        mujoco.mj_forward(m, data)
        data.actuator_force[:] = self.actuator_force[row].cpu().numpy()

    def load_data(self, row: int, data: mujoco.MjData) -> None:
        """Take robot ``row``'s state (time, qpos, qvel) from a host ``data``."""
        import torch

        self.time[row] = float(data.time)
        self.qpos[row] = torch.as_tensor(data.qpos, device=self.device)
        self.qvel[row] = torch.as_tensor(data.qvel, device=self.device)
        self.warmstart[row] = torch.as_tensor(data.qacc_warmstart, device=self.device)

    def close(self) -> None:
        """Drop the captured graphs."""
        self._graphs.clear()


def _marker(device: str) -> Path:
    return kernel_cache_dir() / _MARKER.format(device.replace(":", "_"))


def _announce_compile(device: str) -> None:
    if not _marker(device).exists():
        print(
            f"MuJoCo Warp: compiling kernels for device {device!r} (first use: about 1-2 min on "
            f"a CPU, less on a GPU; cached in {kernel_cache_dir()})",
            flush=True,
        )


def _compiled(device: str, seconds: float) -> None:
    marker = _marker(device)
    if marker.exists():
        return
    print(f"MuJoCo Warp: kernels ready after {seconds:.0f} s (cached for later runs)", flush=True)
    try:
        marker.parent.mkdir(parents=True, exist_ok=True)
        marker.write_text(f"{seconds:.1f}\n")
    except OSError:
        pass
