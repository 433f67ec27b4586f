"""`MimicCore`: the imitation task for N robots of one skill, as array operations.

Everything per control step is computed for all N robots at once: actions to PD targets,
pushes, physics (one backend call), reference lookup, the :class:`BatchState`, reward terms
and tracking errors (:mod:`.rewards`), observation channels (:mod:`.observations`),
termination and truncation. Only what is drawn from a robot's own random generator (model
randomization at reset, pushes when due, observation noise) touches robots one at a time, so
robot i's episode depends only on its own seed. :class:`~mimic_envs.envs.MimicEnv` is this
core with N = 1 and :class:`~mimic_envs.envs.MimicVecEnv` with N robots.

With numpy arrays (the CPU backend) the step's state, reward and observations go through
:mod:`.fused_step`, which compiles the term and channel tables into a few whole-batch calls
over one flat state array; for any other array module (a GPU backend's tensors) the core
builds the :class:`BatchState` and evaluates the tables term by term (:meth:`MimicCore.state`,
:func:`.rewards.evaluate`, :func:`.observations.compute_pool`). Both give the same numbers
to 1e-12 (``tests/envs/test_fused_step.py``); the first observations after a reset are fused
too (in blocks of robots for N > 1).
"""

from __future__ import annotations

import copy
import math
from typing import Any, NoReturn

import numpy as np
from gymnasium.error import ClosedEnvironmentError

from mimic_envs import robots
from mimic_envs.envs import randomization as dr
from mimic_envs.envs import rewards
from mimic_envs.envs.batch_state import NUM_LEG_JOINTS, BatchState, array_namespace
from mimic_envs.envs.body_kinematics import EE_ROWS, leg_points, quat_to_matrix
from mimic_envs.envs.config import MimicEnvConfig
from mimic_envs.envs.control import ActionMapper
from mimic_envs.envs.cycle_rows import CycleRows, Moves
from mimic_envs.envs.device_arrays import DeviceArrays, arrays_for
from mimic_envs.envs.endings import CODES, TERMINATES, TRUNCATES
from mimic_envs.envs.fused_step import FlatState, FusedPool, FusedRewards, as_slice
from mimic_envs.envs.observations import (
    GOAL_STEP,
    ObservationAssembler,
    build_layouts,
    compute_pool,
    noise_scales,
)
from mimic_envs.envs.physics import compile_with_sensors, fall_body_names, make_backend
from mimic_envs.envs.reference_track import ReferenceTrack, check_phase, warn_joint_range
from mimic_envs.references import Reference

RESET_BLOCK = 16
"""Robots whose first observation after a reset is computed in one fused block (numpy). A few
robots finish at most steps (a fall, the end of a flip): the fused calls cost about the same
for 1 to 16 rows (70-75 us here), a fraction of the term-by-term path over the same robots;
more robots take several blocks (N robots at most). ``MimicEnv`` (N = 1) fills the step's own
flat state instead."""


def refuse_copy(*_: Any) -> NoReturn:
    """``__reduce_ex__`` of the core and the envs: no pickle or copy (a copy shares the core)."""
    raise TypeError(
        "a Mimic env cannot be pickled or copied (it holds MuJoCo models, data and physics "
        "threads): make another with gym.make(env.spec) (gym.make_vec for a batched one) "
        "and reset it with the same seed; pass factories, not envs, to process pools"
    )


def _params_on(params: rewards.RewardParams, dev: DeviceArrays) -> rewards.RewardParams:
    """``params`` with its (T, 1) columns moved to the device (read by ``rewards.evaluate``)."""
    out = copy.copy(params)
    for name in ("weight_column", "kernel_column", "imitation_column"):
        object.__setattr__(out, name, dev.put(getattr(params, name)))
    return out


class MimicCore:
    """N robots imitating one reference (see the module docstring).

    Args:
        reference: the reference to imitate.
        config: the env configuration.
        num_envs: N.
        num_threads: physics threads (``None``: every usable core; CPU backend only).
        backend: ``"mujoco"`` (CPU MuJoCo, numpy arrays) or ``"warp"`` (MuJoCo Warp; then the
            per-step work runs on torch tensors on ``device``, see :mod:`.device_arrays`).
        device: the Warp backend's device (``"cpu"``, ``"cuda:0"``).
    """

    def __init__(
        self,
        reference: Reference,
        config: MimicEnvConfig,
        num_envs: int,
        num_threads: int | None = None,
        backend: str = "mujoco",
        device: str = "cpu",
    ) -> None:
        cfg = self.config = config
        self.reference = reference
        self.num_envs = n = num_envs
        self.spec = spec = robots.load(reference.robot)
        warn_joint_range(reference, spec)
        t = cfg.termination
        model, s0 = compile_with_sensors(
            spec, fall_body_names(spec, t.fall_contact, t.hip_contact), cfg.sim.timestep
        )
        self.frame_skip = cfg.sim.frame_skip
        self.dt = float(model.opt.timestep) * self.frame_skip
        self.backend = make_backend(
            backend, model, s0, n, num_threads, device, per_robot_models=cfg.randomization.enabled
        )
        # the host / device boundary (a pass-through for the CPU backend's numpy arrays)
        self._dev = dev = arrays_for(self.backend.qpos)
        look = tuple(cfg.observation.lookahead_steps)
        self.track = ReferenceTrack(reference, spec, self.dt, look, GOAL_STEP)
        self.actions = ActionMapper(spec, cfg.control, GOAL_STEP)
        na = self.actions.num_actions
        self.layouts = build_layouts(
            spec.num_joints + spec.num_wheels, na, len(look), cfg.observation.history_length
        )
        self.assembler = ObservationAssembler(self.layouts, cfg.observation.mode, n)
        self.params = rewards.RewardParams.from_config(cfg.reward)
        rc, half_range = cfg.reward, 0.5 * (spec.joint_upper - spec.joint_lower)
        self.reward_context = rewards.RewardContext(
            dt=self.dt,
            joint_mid=dev.put(0.5 * (spec.joint_lower + spec.joint_upper)),
            joint_soft_half=dev.put(half_range * rc.soft_joint_pos_limit),
            soft_vel_limit=dev.put(rc.soft_joint_vel_limit * spec.velocity_limit),
            soft_torque_limit=dev.put(rc.soft_torque_limit * spec.torque_limit),
        )
        self._params_xp = self.params if dev.on_host else _params_on(self.params, dev)
        self._noise = noise_scales(self.layouts, cfg.noise)  # host: drawn per robot
        self._noise_on = cfg.noise_enabled
        r = cfg.randomization
        self._push_on = r.enabled and r.push_interval_s is not None and r.push_velocity > 0
        self._setup_randomization(model)
        # a writable copy: torch (the Warp backend's arrays) indexes with it
        self.leg_qpos = np.array(spec.leg_qpos_adr, dtype=np.intp)
        self.joint_dofs = np.concatenate([spec.leg_dof_adr, spec.wheel_dof_adr]).astype(np.intp)
        self._max_qvel_sq = cfg.sim.max_qvel**2
        self._max_steps = max(1, round(t.episode_length_s / self.dt))
        self._max_rp = math.inf if t.max_root_pos_error is None else t.max_root_pos_error
        self._max_rr = math.inf if t.max_root_rot_error is None else t.max_root_rot_error
        self._rows_ahead = np.array([0, GOAL_STEP, *look])
        # the reference rows of the episode's cycles, each moved into its cycle, in one table
        self.cycle_rows = rows_table = CycleRows(self.track, self._max_steps)
        # the cycle-invariant reference rows in one table: one lookup per step for all of them
        self._ref_table, self._ref_cols = rows_table.invariant, rows_table.invariant_columns
        self._xp = array_namespace(self.backend.qpos)  # the backend's arrays keep their type
        self._leg_q = as_slice(self.leg_qpos)
        self._joint_v = as_slice(self.joint_dofs)
        # per-robot episode state
        self.rngs: list[np.random.Generator] = [np.random.default_rng() for _ in range(n)]
        self.index = np.zeros(n, dtype=np.intp)
        self.cycle = np.zeros(n, dtype=np.intp)
        self.past_table = False  # whether a robot's cycle is past those of self.cycle_rows
        self.closed = False
        # the state a robot starts an episode in at each reference row (RSI, cycle 0)
        rows = np.arange(self.track.num_rows)
        self._start_qpos = np.tile(self._qpos0, (len(rows), 1))
        self._start_qvel = np.zeros((len(rows), model.nv))
        cycle0 = rows_table.moves_of(np.zeros(len(rows), dtype=np.intp))
        self._write_reference(rows, cycle0, self._start_qpos, self._start_qvel)
        self.steps = np.zeros(n, dtype=np.intp)
        self.next_push = np.zeros(n, dtype=np.intp)
        self.last_action = np.zeros((n, na))
        self.prev_leg_vel = np.zeros((n, NUM_LEG_JOINTS))
        self.dr_params = np.zeros((n, len(dr.DR_PARAM_NAMES)))
        self.ctrl = np.zeros((n, model.nu))
        # the tables compiled into a few whole-batch calls, for numpy arrays (fused_step)
        self.flat_state: FlatState | None = None
        self._reset_state: FlatState | None = None
        if self._xp is np:
            probe = self.state(slice(None), self.last_action)
            self.flat_state = FlatState(self, probe)
            self._fused_rewards = FusedRewards(self.params, self.reward_context, self.flat_state)
            self._fused_pool = FusedPool(self.layouts, self.flat_state)
            if n > 1:  # the robots just reset, RESET_BLOCK (or N) at a time (same columns)
                self._reset_state = FlatState(self, probe, rows=min(RESET_BLOCK, n))

    @property
    def episode_steps(self) -> int:
        """Control steps after which an episode times out (``termination__episode_length_s``)."""
        return self._max_steps

    def set_episode_steps(self, steps: int) -> None:
        """Time episodes out after ``steps`` control steps (``max_episode_steps``);
        ``config.termination.episode_length_s`` becomes ``steps * dt``."""
        self.config = self.config.replace(termination__episode_length_s=steps * self.dt)
        self._max_steps = steps
        self.cycle_rows.resize(steps)
        self.past_table = bool(self.cycle.max() >= self.cycle_rows.num_cycles)

    def _setup_randomization(self, m: Any) -> None:
        self._dr_ids = dr.ModelIds.find(m, self.spec)
        self.base_id = self._dr_ids.base_body
        self._nominal = dr.NominalModel.capture(m)
        self._qpos0 = m.qpos0.copy()

    __reduce_ex__ = refuse_copy

    # ----------------------------------------------------------------------------- resets
    def reset_rows(self, rows: np.ndarray, phase: float | None = None) -> None:
        """Start new episodes for robots ``rows`` (RSI), drawing from each robot's generator."""
        cfg, tr, b = self.config, self.track, self.backend
        self.check_open()
        if phase is not None:  # before any robot draws from its generator
            check_phase(phase)
        randomize = cfg.randomization.enabled  # off: the model keeps the user's edits
        for i in rows.tolist():  # each robot's draws from its own generator, in a fixed order
            rng = self.rngs[i]
            if randomize:
                self.dr_params[i] = dr.randomize_model(
                    b.models[i], self._nominal, rng, cfg.randomization, self._dr_ids
                )
            self.index[i] = tr.start_index(cfg.reference.init_phase, rng, phase)
            if self._push_on:
                self.next_push[i] = dr.sample_push_delay(
                    rng, cfg.randomization.push_interval_s, self.dt
                )
        self.cycle[rows] = 0
        self.past_table = bool(self.cycle.max() >= self.cycle_rows.num_cycles)
        self.steps[rows] = 0
        start = self.index[rows]
        dev = self._dev
        b.time[rows] = 0.0
        b.qpos[rows] = dev.put(self._start_qpos[start])
        b.qvel[rows] = dev.put(self._start_qvel[start])
        self.last_action[rows] = 0.0
        self.ctrl[rows] = self._targets(self.last_action[rows], rows)
        b.forward(rows, self.ctrl[rows])
        self.prev_leg_vel[rows] = self._start_qvel[start][:, self.joint_dofs[:NUM_LEG_JOINTS]]

    def set_state_from_reference(self, rows: np.ndarray, offset: int = 0) -> None:
        """Write the reference state ``offset`` steps ahead into robots ``rows`` (base pose,
        world linear / body angular velocity, joints, wheels) and recompute their sensors."""
        b, dev = self.backend, self._dev
        qpos, qvel = dev.host(b.qpos[rows]), dev.host(b.qvel[rows])
        self._write_reference(*self.rows_ahead(rows, offset), qpos, qvel)
        b.qpos[rows], b.qvel[rows] = dev.put(qpos), dev.put(qvel)
        b.forward(rows, self.ctrl[rows])

    def _write_reference(
        self, r: np.ndarray, moves: tuple[np.ndarray, ...], qpos: np.ndarray, qvel: np.ndarray
    ) -> None:
        """Write reference rows ``r`` moved by ``moves`` (:meth:`cycle_moves`) into the states
        ``qpos`` (R, nq), ``qvel`` (R, nv): base pose, world linear / body angular velocity,
        joints and wheels (the other entries are kept)."""
        tr = self.track
        w = tr.world_moved(r, *moves)
        qpos[:, 0:3], qpos[:, 3:7] = w["pos"], w["quat"]
        qpos[:, self.leg_qpos] = tr.joint_pos[r]
        qvel[:, 0:3], qvel[:, 3:6] = w["lin_vel"], tr.ang_vel_body[r]
        qvel[:, self.joint_dofs] = tr.joint_vel[r]

    def observe_rows(self, rows: np.ndarray) -> Any:
        """Observations of robots ``rows`` just reset (their history starts here)."""
        rs = self._reset_state
        if rs is None and self.flat_state is not None and len(rows) == 1:  # N = 1, fused
            s = self.flat_state.fill(self.last_action)
            pool = self.observation_pool(s, rows)
        elif rs is not None:  # fused, a block of robots at a time (the last one repeated to fill)
            size = len(rs.flat)
            pad = -len(rows) % size
            padded = np.concatenate([rows, np.repeat(rows[-1:], pad)]) if pad else rows
            blocks = []
            for block in padded.reshape(-1, size):
                s = rs.fill(self.last_action[block], block)
                blocks.append(self.observation_pool(s, block))
            pool = np.concatenate(blocks)[: len(rows)]
        else:
            s = self.state(rows, self.last_action[rows])
            pool = self.observation_pool(s, rows)
        self._add_noise(pool, rows)
        return self.assembler.first(pool, rows)

    # ------------------------------------------------------------------------------ steps
    def _targets(self, a: np.ndarray, rows: Any) -> np.ndarray:
        if not self.actions.needs_reference:
            return self.actions.targets(a)
        g = self.index[rows] + GOAL_STEP
        tr = self.track
        return self.actions.targets(a, tr.joint_pos[g], tr.wheel_vel[g])

    def step(
        self, actions: Any, frozen: np.ndarray | None = None
    ) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One control step of every robot; returns (obs, reward, terminated, truncated, info)
        with arrays of leading axis N (no resets here: the caller resets finished robots).

        ``frozen`` (N,) marks robots the caller resets right after this step (a NEXT_STEP
        autoreset): they draw nothing from their generators (no push, no observation noise),
        so that their next episode draws what a ``gym.make`` env's ``reset()`` would."""
        self.check_open()  # PD targets are computed on the host (from the reference rows)
        a, nan = self.actions.process(self._dev.host(actions), self.num_envs)
        b = self.backend
        if self._push_on:
            r = self.config.randomization
            due = self.steps >= self.next_push
            if frozen is not None:
                due &= ~frozen
            for i in np.flatnonzero(due).tolist():
                rng = self.rngs[i]
                b.qvel[i, 0:2] += self._dev.put(dr.sample_push(rng, r.push_velocity))
                self.next_push[i] = self.steps[i] + dr.sample_push_delay(
                    rng, r.push_interval_s, self.dt
                )
        self.ctrl[:] = self._targets(a, slice(None))
        bad_start = self._bad_first_states()
        failed = b.step(self.ctrl, self.frame_skip)
        if bad_start is not None:
            failed |= bad_start
        self.steps += 1
        self._advance()
        return self._finish(a, nan, failed, frozen)

    def _bad_first_states(self) -> np.ndarray | None:
        """(N,) robots about to take an episode's first step from a state not finite or too
        fast (set by hand, a bad reference), or None when none starts. MuJoCo resets such a
        state to time 0 in the first substep, which from an episode's start (time 0) the CPU
        backend's time check cannot see. (MuJoCo Warp resets nothing: its backend finds a
        non-finite state itself.)"""
        start = self.steps == 0
        if not self._dev.on_host or not start.any():
            return None
        v, q = self.backend.qvel, self.backend.qpos
        with np.errstate(invalid="ignore", over="ignore"):
            ok = (np.vecdot(v, v) < self._max_qvel_sq) & np.isfinite(np.vecdot(q, q))
        return start & ~ok

    def playback_step(self) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One control step with every robot set to the reference kinematically (no physics)."""
        self.check_open()
        rows = np.arange(self.num_envs)
        self.steps += 1
        self._advance()
        self.backend.time[:] += self.dt
        a = np.zeros_like(self.last_action)
        self.ctrl[:] = self._targets(a, slice(None))  # the sensors' actuator forces read them
        self.set_state_from_reference(rows)
        return self._finish(a, np.zeros(self.num_envs, dtype=bool), np.zeros(self.num_envs, bool))

    def cycle_moves(self, rows: Any) -> Moves:
        """The moves of robots ``rows`` from cycle 0 into their current cycle, as
        :meth:`ReferenceTrack.world_moved` takes them: ``Rz^T`` (R, 3, 3), ``Lz^T`` (R, 4, 4)
        and the shift (R, 3)."""
        return self.cycle_rows.moves_of(self.cycle[rows])

    def rows_ahead(self, rows: Any, offset: int) -> tuple[np.ndarray, Moves]:
        """The track rows ``offset`` control steps from robots ``rows``' current ones (any
        offset, negative too) and the moves of the cycles they fall in (:meth:`cycle_moves`).

        A cyclic reference continues into earlier and later cycles, each moved by the
        reference's root offset; a non-cyclic one holds its first frame before the start and
        its last after the end."""
        tr, n = self.track, self.track.num_steps
        ahead = self.index[rows] + int(offset)
        if not tr.cyclic:
            return np.clip(ahead, 0, n), self.cycle_moves(rows)
        cycles, local = np.divmod(self.cycle[rows] * n + ahead, n)
        return local, self.cycle_rows.moves_of(cycles)

    def _advance(self) -> None:
        tr, n = self.track, self.track.num_steps
        self.index += 1
        if tr.cyclic:
            wrapped = self.index >= n
            if wrapped.any():
                np.subtract(self.index, n, out=self.index, where=wrapped)
                self.cycle += wrapped
                # past the episode's cycles (playback): FlatState computes those robots' rows
                self.past_table = int(self.cycle.max()) >= self.cycle_rows.num_cycles
        else:
            np.minimum(self.index, n, out=self.index)

    def state(self, rows: Any, action: np.ndarray) -> BatchState:
        """The :class:`BatchState` of robots ``rows`` (a slice or index array)."""
        b, tr = self.backend, self.track
        qpos, qvel = b.qpos[rows], b.qvel[rows]
        quat = qpos[:, 3:7]
        rot = quat_to_matrix(quat)
        jp = qpos[:, self._leg_q]
        ang_b = qvel[:, 3:6]
        links = leg_points(self.spec, jp)
        ahead = self.index[rows][:, None] + self._rows_ahead  # now, goal, lookahead steps
        ref = tr.world_moved(ahead, *self.cycle_moves(rows))
        table, col = self._ref_table[ahead], self._ref_cols
        now, goal = table[:, 0], table[:, 1]
        xp = self._xp
        sim = dict(
            root_pos=qpos[:, 0:3],
            root_quat=quat,
            root_rot=rot,
            root_lin_vel=qvel[:, 0:3],
            root_ang_vel_body=ang_b,
            root_ang_vel=xp.matmul(rot, ang_b[:, :, None])[:, :, 0],
            joint_pos=jp,
            joint_vel=qvel[:, self._joint_v],
            link_pos_body=links,
            ee_rel=xp.matmul(links[:, EE_ROWS], rot.swapaxes(1, 2)),
            contacts=b.contacts[rows],
            fell=b.fell[rows],
            actuator_force=b.actuator_force[rows],
        )
        # the reference and the robots' bookkeeping live on the host (numpy); on a device
        # backend they cross the boundary here, once per step
        host = dict(
            action=action,
            last_action=self.last_action[rows],
            prev_leg_vel=self.prev_leg_vel[rows],
            dr_params=self.dr_params[rows],
            ref_root_pos=ref["pos"][:, 0],
            ref_root_quat=ref["quat"][:, 0],
            ref_root_lin_vel=ref["lin_vel"][:, 0],
            ref_root_ang_vel=ref["ang_vel"][:, 0],
            ref_joint_pos=now[:, col["joint_pos"]],
            ref_joint_vel=now[:, col["joint_vel"]],
            ref_ee_rel=ref["ee_rel"][:, 0],
            goal_root_pos=ref["pos"][:, 1],
            goal_root_quat=ref["quat"][:, 1],
            goal_lin_vel_body=goal[:, col["lin_vel_body"]],
            goal_ang_vel_body=goal[:, col["ang_vel_body"]],
            goal_joint_pos=goal[:, col["joint_pos"]],
            goal_joint_vel=goal[:, col["joint_vel"]],
            goal_phase=goal[:, col["phase"]],
            goal_gravity=goal[:, col["gravity"]],
            goal_ee_pos=ref["ee_rel"][:, 1] + ref["pos"][:, 1, None, :],
            goal_ee_body=goal[:, col["ee_body"]].reshape(len(goal), -1, 3),
            look_root_pos=ref["pos"][:, 2:],
            look_joint_pos=table[:, 2:, col["joint_pos"]],
        )
        if not self._dev.on_host:
            host = {k: self._dev.put(v) for k, v in host.items()}
        return BatchState(**sim, **host, xp=xp)

    # Two hooks for envs that keep this task but not its reward or observation (the Eureka
    # envs of reference_gen.eureka.env): a subclass overrides them, nothing else changes.
    def evaluate_reward(
        self, s: BatchState, diverged: np.ndarray | None
    ) -> tuple[Any, dict[str, Any], dict[str, Any]]:
        """(reward (N,), reward terms {name: (N,)}, tracking errors {name: (N,)}) of state ``s``.

        ``diverged`` marks robots whose state is not finite (their outputs are zeroed
        afterwards). The default is the imitation reward of :mod:`.rewards`: fused
        (:mod:`.fused_step`) when ``s`` is the core's flat state, term by term otherwise.
        """
        fs = self.flat_state
        if fs is None or not fs.holds(s):
            return rewards.evaluate(s, self._params_xp, self.reward_context)
        reward, values, errors = self._fused_rewards(s, fs.flat)
        return reward, dict(zip(rewards.TERM_NAMES, values.T, strict=True)), errors

    def observation_pool(self, s: BatchState, rows: Any) -> Any:
        """Every observation channel of robots ``rows`` of state ``s``: (N, pool size).

        The default computes the channels of :mod:`.observations` that ``self.layouts`` lays
        out (fused when ``s`` is the core's flat state); a subclass that replaces
        ``self.layouts`` computes its own channels here.
        """
        for fs in (self.flat_state, self._reset_state):
            if fs is not None and fs.holds(s):
                return self._fused_pool(s, fs.flat)
        return compute_pool(s, self.layouts)

    def _add_noise(self, pool: Any, rows: Any) -> None:
        if not self._noise_on:
            return
        ids = range(self.num_envs) if isinstance(rows, slice) else rows.tolist()
        # one draw per noisy entry: a noise-free channel, added or removed, leaves every
        # robot's random stream (and so its pushes and later noise) as it was
        at = np.flatnonzero(self._noise)
        widths = self._noise[at]
        if not self._dev.on_host:  # drawn on the host (each robot's generator), moved at once
            draws = np.zeros((len(ids), len(self._noise)))
            for k, i in enumerate(ids):
                draws[k, at] = dr.sample_observation_noise(self.rngs[i], widths)
            pool += self._dev.put(draws)
            return
        for k, i in enumerate(ids):
            pool[k, at] += dr.sample_observation_noise(self.rngs[i], widths)

    def _finish(
        self, a: np.ndarray, nan: np.ndarray, failed: np.ndarray, frozen: np.ndarray | None = None
    ) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        v, dev, xp = self.backend.qvel, self._dev, self._xp
        with np.errstate(invalid="ignore", over="ignore"):
            diverged = failed | ~(xp.vecdot(v, v) < self._max_qvel_sq)
            fs = self.flat_state
            s = self.state(slice(None), a) if fs is None else fs.fill(a)
            reward, terms, errors = self.evaluate_reward(s, diverged)
            pool = self.observation_pool(s, slice(None))
        fell, leg_vel = s.fell, s.leg_vel
        if not dev.on_host:  # the observations stay on the device; the rest is bookkeeping
            pool = xp.where(diverged[:, None] & ~xp.isfinite(pool), 0.0, pool)
            diverged, fell, leg_vel = dev.host(diverged), dev.host(fell), dev.host(leg_vel)
            reward, terms, errors = dev.host(reward), dev.host(terms), dev.host(errors)
        if diverged.any():
            if dev.on_host:
                pool[diverged] = np.nan_to_num(pool[diverged], nan=0.0, posinf=0.0, neginf=0.0)
            reward = np.where(diverged, 0.0, reward)
            terms = {k: np.where(diverged, 0.0, x) for k, x in terms.items()}
            errors = {k: np.where(diverged, np.nan, x) for k, x in errors.items()}
        if frozen is None or not frozen.any():
            self._add_noise(pool, slice(None))
        elif self._noise_on:
            live = np.flatnonzero(~frozen)
            part = pool[live]
            self._add_noise(part, live)
            pool[live] = part
        checked = self.steps > self.config.termination.grace_steps
        reason = np.zeros(self.num_envs, dtype=np.int8)
        tr = self.track
        # the lowest priority first: a later ending overwrites an earlier one
        reason[self.steps >= self._max_steps] = CODES["timeout"]
        if not tr.cyclic:
            reason[self.index >= tr.num_steps] = CODES["reference_end"]
        pose = (errors["E_RP"] > self._max_rp) | (errors["E_RR"] > self._max_rr)
        reason[checked & pose] = CODES["pose_deviation"]
        reason[checked & fell] = CODES["fell"]
        reason[diverged] = CODES["diverged"]
        self.last_action[:] = a
        self.prev_leg_vel[:] = leg_vel
        info = {
            "reward_terms": terms,
            "tracking_errors": errors,
            "termination_reason": reason,
            "diverged": diverged,
            "action_nan": nan,
            "phase": tr.phase[self.index],
            "cycle": self.cycle.copy(),
        }
        terminated, truncated = TERMINATES[reason], TRUNCATES[reason]
        return self.assembler(pool), np.asarray(reward, dtype=float), terminated, truncated, info

    def check_open(self) -> None:
        """Raise ``gym.error.ClosedEnvironmentError`` once :meth:`close` has run."""
        if self.closed:
            raise ClosedEnvironmentError(
                "this env is closed: make a new one (gym.make or gym.make_vec)"
            )

    def close(self) -> None:
        """Stop the physics threads and drop the tables, states and models (a closed core
        refuses resets: :meth:`check_open`)."""
        self.closed = True
        self.backend.close()
        self.flat_state = self._reset_state = self._fused_rewards = self._fused_pool = None
        self._start_qpos = self._start_qvel = None
        self.cycle_rows.release()
