"""Physics backends: states and controls of N robots in, k substeps for all, arrays out.

The env core talks to one backend object (:class:`PhysicsBackend`). The CPU backend,
:class:`MujocoCpuBackend`, steps all N robots in one call of MuJoCo's multithreaded
``mujoco.rollout.Rollout`` (a persistent C++ thread pool; no Python loop over robots), one
``MjModel`` per robot so that friction, masses, motor strength and PD gains can differ per
robot. The MuJoCo Warp backend (:mod:`.warp_backend`, GPU or Warp's CPU device) is a second
class with the same attributes, its arrays torch tensors; :func:`make_backend` picks one.

What the backend returns, per robot: the full physics state (``qpos``, ``qvel``, time) after
the last substep, and sensors added to the model at construction, read at the last
substep: end-effector and fall-geom ground contacts (MuJoCo ``contact`` sensors) and the
actuator forces (``actuatorfrc``). Like ``mj_step``'s own ``data.contact`` and
``data.actuator_force``, these describe the state one substep before the final integration.

MuJoCo's warm start of the constraint solver (``qacc_warmstart``) is carried from one control
step to the next as the last substep's acceleration, so a robot's physics does not depend on
which thread or which batch it ran in: robot i of N steps exactly as a lone robot does.
"""

from __future__ import annotations

import copy
import math
import os
from typing import Protocol

import mujoco
import numpy as np
from mujoco import rollout

from mimic_envs.robots import LEGS, RobotSpec

_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS


def usable_cores() -> int:
    """CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def check_threads(num_threads: int | None) -> int:
    """The rollout thread count: ``None`` = every usable core; more than the cores is an error."""
    cores = usable_cores()
    if num_threads is None:
        return cores
    if isinstance(num_threads, bool) or not isinstance(num_threads, int | np.integer):
        raise ValueError(f"num_threads must be an integer, got {num_threads!r}")
    if not 1 <= int(num_threads) <= cores:
        raise ValueError(
            f"num_threads={num_threads} but this machine has {cores} usable core(s); pass "
            f"1..{cores} or leave it unset for all of them"
        )
    return int(num_threads)


def _add_sensor(ms: mujoco.MjSpec, kind: mujoco.mjtSensor, objtype: mujoco.mjtObj, name: str,
                ref: str | None = None) -> None:  # fmt: skip
    s = ms.add_sensor()
    s.type, s.objtype, s.objname = kind, objtype, name
    if ref is not None:  # contact sensor: against the floor, report "found" (a count), 1 slot
        s.reftype, s.refname = mujoco.mjtObj.mjOBJ_GEOM, ref
        s.intprm[0], s.intprm[1], s.intprm[2] = 1, 0, 1


def compile_with_sensors(
    spec: RobotSpec, fall_bodies: list[str], timestep: float | None
) -> tuple[mujoco.MjModel, int]:
    """The robot's model plus contact and actuator-force sensors; returns (model, first index
    of the sensors added here in ``sensordata``)."""
    base = spec.compile_model()
    ms = mujoco.MjSpec.from_file(str(spec.xml_path))
    obj, sens = mujoco.mjtObj, mujoco.mjtSensor
    for g in spec.contact_geoms:
        _add_sensor(ms, sens.mjSENS_CONTACT, obj.mjOBJ_GEOM, g, "floor")
    for b in fall_bodies:
        _add_sensor(ms, sens.mjSENS_CONTACT, obj.mjOBJ_BODY, b, "floor")
    for i in range(base.nu):
        _add_sensor(ms, sens.mjSENS_ACTUATORFRC, obj.mjOBJ_ACTUATOR, base.actuator(i).name)
    model = ms.compile()
    if timestep is not None:
        model.opt.timestep = timestep
    return model, base.nsensordata


def solver_free_sensors(model: mujoco.MjModel) -> bool:
    """Whether no sensor of ``model`` reads the constraint solver's result: only actuator
    forces and contact sensors that report contacts found (not their forces)."""
    sens = mujoco.mjtSensor
    for kind, prm in zip(model.sensor_type.tolist(), model.sensor_intprm.tolist(), strict=True):
        if kind == sens.mjSENS_ACTUATORFRC or (kind == sens.mjSENS_CONTACT and prm[0] == 1):
            continue
        return False
    return True


def fall_body_names(spec: RobotSpec, fall_contact: bool, hip_contact: bool) -> list[str]:
    """Bodies whose ground contact is a fall (base and thighs; hips on request)."""
    out = [spec.base_body, *spec.thigh_bodies] if fall_contact else []
    if hip_contact:
        out += [f"{leg}_hip" for leg in LEGS]
    return out


class PhysicsBackend(Protocol):
    """What the env core needs from a physics engine (arrays with a leading axis N: numpy for
    :class:`MujocoCpuBackend`, torch tensors on the device for the Warp backend)."""

    num_envs: int
    models: list[mujoco.MjModel]
    qpos: np.ndarray
    """(N, nq) view of the state."""
    qvel: np.ndarray
    """(N, nv) view of the state."""
    time: np.ndarray
    """(N,) simulated time, s."""
    contacts: np.ndarray
    """(N, 4) end-effector ground contacts (0/1)."""
    fell: np.ndarray
    """(N,) bool: a fall geom touches the ground."""
    actuator_force: np.ndarray
    """(N, nu) actuator forces."""

    def step(self, ctrl: np.ndarray, nstep: int) -> np.ndarray:
        """Simulate ``nstep`` substeps of every robot with controls ``ctrl`` (N, nu); returns a
        (N,) bool mask of robots whose simulation failed (MuJoCo reset them)."""
        ...

    def forward(self, rows: np.ndarray, ctrl: np.ndarray) -> None:
        """Recompute the sensors of robots ``rows`` at their current state and controls
        ``ctrl`` (len(rows), nu) (after a reset), and clear their warm start."""
        ...

    def sync_data(self, row: int, data: mujoco.MjData, ctrl: np.ndarray) -> None:
        """Write robot ``row``'s state into the host ``data`` and recompute it there
        (``mj_forward``), keeping the actuator forces of the last substep (``MimicEnv.data``)."""
        ...

    def load_data(self, row: int, data: mujoco.MjData) -> None:
        """Take robot ``row``'s state from the host ``data`` (edits made through
        ``MimicEnv.data``)."""
        ...

    def close(self) -> None:
        """Release what the backend holds (threads, device memory); it steps no more."""
        ...


class MujocoCpuBackend:
    """N robots on CPU MuJoCo, stepped by a persistent ``mujoco.rollout.Rollout`` pool.

    Beyond :class:`PhysicsBackend`, the fused numpy step (:mod:`.fused_step`) reads the whole
    physics state ``state`` (N, time + qpos + qvel + ...) and writes the sensors straight into
    its own arrays with :meth:`sensors_into`.

    Args:
        model: the robot's model with sensors (:func:`compile_with_sensors`).
        sensor_start: index of the first added sensor in ``sensordata``.
        num_envs: N.
        num_threads: rollout threads (``None``: every usable core).
        per_robot_models: give every robot its own ``MjModel`` copy (needed for per-robot
            randomization; otherwise all robots share ``model``).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        sensor_start: int,
        num_envs: int,
        num_threads: int | None = None,
        per_robot_models: bool = False,
    ) -> None:
        self.num_envs = n = num_envs
        self.num_threads = min(check_threads(num_threads), n)
        self.models = [copy.copy(model) for _ in range(n)] if per_robot_models else [model] * n
        self._model = model
        self._datas = [mujoco.MjData(model) for _ in range(self.num_threads)]
        # resets' forward passes run on the calling thread: a data of its own stays in its
        # cache (one of the pool's is warm in a worker's; 2-3x slower here, measured)
        self._forward_data = mujoco.MjData(model) if self.num_threads > 1 else self._datas[0]
        self._solver_free = solver_free_sensors(model)
        self._pool = rollout.Rollout(nthread=self.num_threads) if self.num_threads > 1 else None
        self.nstate = mujoco.mj_stateSize(model, _STATE)
        nq, nv, nu = model.nq, model.nv, model.nu
        self.state = np.zeros((n, self.nstate))
        d = self._datas[0]
        mujoco.mj_getState(model, d, self.state[0], _STATE)
        self.state[:] = self.state[0]
        self.time = self.state[:, 0]
        self.qpos = self.state[:, 1 : 1 + nq]
        self.qvel = self.state[:, 1 + nq : 1 + nq + nv]
        self.warmstart = np.zeros((n, nv))
        self.sensordata = np.zeros((n, model.nsensordata))
        s0 = sensor_start
        self._contact = slice(s0, s0 + len(LEGS))  # one per end effector
        self._fall = slice(s0 + len(LEGS), model.nsensordata - nu)
        self._force = slice(model.nsensordata - nu, model.nsensordata)
        self._out_state: np.ndarray | None = None
        self._out_sens: np.ndarray | None = None
        self._ctrl: np.ndarray | None = None
        self._nq, self._nv = nq, nv
        # views of the first MjData's arrays, kept (each attribute read makes a new view)
        d0 = self._datas[0]
        self._d_qvel, self._d_ctrl = d0.qvel, d0.ctrl
        self._d_warm, self._d_sens = d0.qacc_warmstart, d0.sensordata
        self._substep = float(model.opt.timestep)

    # the arrays the terms read, from the sensors
    @property
    def contacts(self) -> np.ndarray:
        return np.minimum(self.sensordata[:, self._contact], 1.0)

    @property
    def fell(self) -> np.ndarray:
        return self.sensordata[:, self._fall].sum(axis=1) > 0

    @property
    def actuator_force(self) -> np.ndarray:
        return self.sensordata[:, self._force]

    def sensors_into(
        self, contacts: np.ndarray, actuator_force: np.ndarray, rows: np.ndarray | None = None
    ) -> np.ndarray:
        """:attr:`contacts` and :attr:`actuator_force` of every robot (or of ``rows``) written
        into the given arrays (the fused step's flat state); returns :attr:`fell`."""
        sd = self.sensordata if rows is None else self.sensordata[rows]
        np.minimum(sd[:, self._contact], 1.0, out=contacts)
        actuator_force[...] = sd[:, self._force]
        return np.add.reduce(sd[:, self._fall], axis=1) > 0

    def step(self, ctrl: np.ndarray, nstep: int) -> np.ndarray:
        span = nstep * self._substep
        t_expected = self.time + span
        if self.num_envs == 1:
            self._step_one(ctrl, nstep)
        else:
            self._step_rollout(ctrl, nstep)
        # MuJoCo resets a robot whose simulation became unstable (time restarts at 0): its
        # carried warm start (a velocity difference across the reset) is meaningless
        failed = np.abs(self.time - t_expected) > 1e-6 * max(1.0, span)
        ws = self.warmstart
        # (a reset the time check misses: a warm start that is not finite)
        if np.logical_or.reduce(failed) or not math.isfinite(np.add.reduce(ws, axis=None)):
            ws[failed | ~np.isfinite(ws).all(axis=1)] = 0.0
        return failed

    def _step_one(self, ctrl: np.ndarray, nstep: int) -> None:
        """N = 1: ``mj_step`` on one ``MjData``: what ``rollout`` does for each robot (same
        state, sensors and carried warm start, bit for bit) without its per-call setup."""
        m, d = self.models[0], self._datas[0]
        state = self.state[0]
        mujoco.mj_setState(m, d, state, _STATE)
        self._d_warm[:] = self.warmstart[0]
        self._d_ctrl[:] = ctrl[0]
        if nstep > 1:
            mujoco.mj_step(m, d, nstep - 1)
        v_prev = self._d_qvel.copy()
        mujoco.mj_step(m, d)
        mujoco.mj_getState(m, d, state, _STATE)
        self.sensordata[0] = self._d_sens
        # the warm start carried on, computed exactly as after a rollout
        v_prev -= self._d_qvel
        np.divide(v_prev, -self._substep, out=self.warmstart[0])

    def _step_rollout(self, ctrl: np.ndarray, nstep: int) -> None:
        n, m = self.num_envs, self._model
        if self._out_state is None or self._out_state.shape[1] != nstep:
            self._out_state = np.zeros((n, nstep, self.nstate))
            self._out_sens = np.zeros((n, nstep, m.nsensordata))
            self._ctrl = np.zeros((n, nstep, m.nu))
        self._ctrl[:] = ctrl[:, None, :]
        args = (self.models, self._datas, self.state, self._ctrl)
        kw = {"nstep": nstep, "initial_warmstart": self.warmstart, "state": self._out_state,
              "sensordata": self._out_sens, "skip_checks": True}  # fmt: skip
        if self._pool is not None:
            self._pool.rollout(*args, **kw)
        else:
            rollout.rollout(*args, **kw)
        out = self._out_state
        nq = self._nq
        ws = self.warmstart
        v_prev = out[:, -2, 1 + nq : 1 + nq + self._nv] if nstep > 1 else self.qvel
        np.subtract(v_prev, out[:, -1, 1 + nq : 1 + nq + self._nv], out=ws)
        # the last substep's acceleration: what mj_step leaves in qacc_warmstart
        np.divide(ws, -self._substep, out=ws)
        self.state[:] = out[:, -1]
        self.sensordata[:] = self._out_sens[:, -1]

    def forward(self, rows: np.ndarray, ctrl: np.ndarray) -> None:
        rows = np.asarray(rows)
        # Only the sensors are kept, and the contacts found and actuator forces do not depend
        # on the constraint solver: skipping its iterations (their warm start is arbitrary
        # here) makes this forward pass 2-3x cheaper and gives the same sensors
        # (tests/envs/test_physics_backend.py); a model with any other sensor (a robot XML's
        # own) keeps the full solve (solver_free_sensors).
        models = (
            []
            if not self._solver_free
            else list({id(self.models[i]): self.models[i] for i in rows.tolist()}.values())
        )
        iterations = [m.opt.iterations for m in models]
        for m in models:
            m.opt.iterations = 0
        d = self._forward_data
        try:
            for k, i in enumerate(rows.tolist()):
                mujoco.mj_setState(self.models[i], d, self.state[i], _STATE)
                d.ctrl[:] = ctrl[k]  # the actuator-force sensors read them
                mujoco.mj_forward(self.models[i], d)
                self.sensordata[i] = d.sensordata
        finally:
            for m, n in zip(models, iterations, strict=True):
                m.opt.iterations = n
        self.warmstart[rows] = 0.0

    def sync_data(self, row: int, data: mujoco.MjData, ctrl: np.ndarray) -> None:
        """Write robot ``row``'s state into ``data`` and recompute its derived quantities
        (``mj_forward``), keeping the actuator forces of the last substep."""
        m = self.models[row]
        mujoco.mj_resetData(m, data)
        mujoco.mj_setState(m, data, self.state[row], _STATE)
        data.ctrl[:] = ctrl
        data.qacc_warmstart[:] = self.warmstart[row]
        mujoco.mj_forward(m, data)
        data.actuator_force[:] = self.actuator_force[row]

    def load_data(self, row: int, data: mujoco.MjData) -> None:
        """Take robot ``row``'s state (time, qpos, qvel, act) from ``data``."""
        mujoco.mj_getState(self.models[row], data, self.state[row], _STATE)
        self.warmstart[row] = data.qacc_warmstart

    def close(self) -> None:
        """Stop the thread pool and drop the models and datas (a closed backend steps no more)."""
        if self._pool is not None:
            self._pool.close()
            self._pool = None
        self.models, self._datas, self._forward_data = [], [], None
        self._d_qvel = self._d_ctrl = self._d_warm = self._d_sens = None  # views of a data
        self._out_state = self._out_sens = self._ctrl = None


BACKENDS: tuple[str, ...] = ("mujoco", "warp")
"""``backend=`` values: CPU MuJoCo (numpy arrays) or MuJoCo Warp (torch tensors on a device)."""


def make_backend(
    name: str,
    model: mujoco.MjModel,
    sensor_start: int,
    num_envs: int,
    num_threads: int | None = None,
    device: str = "cpu",
    per_robot_models: bool = False,
) -> PhysicsBackend:
    """The backend called ``name`` (:data:`BACKENDS`); errors say what to pass or install."""
    if name == "mujoco":
        if str(device) != "cpu":
            raise ValueError(
                f'device={device!r} needs backend="warp"; the "mujoco" backend runs on the CPU'
            )
        return MujocoCpuBackend(model, sensor_start, num_envs, num_threads, per_robot_models)
    if name == "warp":
        from mimic_envs.envs.warp_backend import WarpBackend

        return WarpBackend(model, sensor_start, num_envs, str(device), per_robot_models)
    raise ValueError(f"backend={name!r} is not one of {', '.join(map(repr, BACKENDS))}")
