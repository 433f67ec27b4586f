"""`StepTerms`: the per-step math of the imitation env (observation pool, reward, errors).

This is the hot path, written for a small, fixed number of numpy calls per step whatever the
robot:

1. one ``concatenate`` of cached views of ``qpos``, ``qvel``, ``actuator_force``, ``xpos``
   and ``site_xpos`` ("raw"), then gathers with precomputed index arrays;
2. one ``(rows, 3) @ R`` product turns every world point and vector the observation needs
   into the base frame;
3. one packed difference ``x - y`` of the simulated state against the packed reference row
   (:attr:`ReferenceTrack.track`) gives, through one ``add.reduceat``, the six squared
   imitation errors (the seventh, rotation, is an angle) and three regularizer sums;
4. ground contacts come from one lookup of every contact's geoms in a geom -> category table.

:func:`mimic_envs.envs.rewards.imitation_errors` and friends compute the same numbers term by
term; the tests check that both agree.
"""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np

from mimic_envs.envs import rewards
from mimic_envs.envs.config import MimicEnvConfig
from mimic_envs.envs.observations import Layouts
from mimic_envs.envs.reference_track import ReferenceTrack
from mimic_envs.robots import LEGS, RobotSpec

CAT_FALL = 4
"""Contact category of the geoms whose ground contact is a fall (0-3: the end effectors)."""
CAT_OTHER = 5


def _id(model: mujoco.MjModel, kind: mujoco.mjtObj, name: str) -> int:
    i = mujoco.mj_name2id(model, kind, name)
    if i < 0:
        raise ValueError(f"robot model has no {kind.name[6:].lower()} named {name!r}")
    return i


class StepTerms:
    """Computes the observation pool, reward terms, tracking errors and contact flags.

    Args:
        model, data: the env's MuJoCo model and data (views into ``data`` are cached).
        spec: the robot.
        track: the reference at control rate.
        layouts: observation layouts (the pool order).
        cfg: the env config (reward and termination groups are used).
        dt: control period, s.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        spec: RobotSpec,
        track: ReferenceTrack,
        layouts: Layouts,
        cfg: MimicEnvConfig,
        dt: float,
    ) -> None:
        body, site, geom = (
            mujoco.mjtObj.mjOBJ_BODY,
            mujoco.mjtObj.mjOBJ_SITE,
            mujoco.mjtObj.mjOBJ_GEOM,
        )
        self.base_id = _id(model, body, spec.base_body)
        ee_sites = np.array([_id(model, site, s) for s in spec.end_effector_sites])
        links = np.array([_id(model, body, b) for b in spec.thigh_bodies + spec.calf_bodies])
        self.ee_geoms = np.array([_id(model, geom, g) for g in spec.contact_geoms])
        self.geom_category = self._contact_table(model, spec, cfg)
        self._lut = self.geom_category.tolist()
        self._flags = np.zeros(4)
        self._data, self._track = data, track
        leg_q, leg_dof = np.asarray(spec.leg_qpos_adr), np.asarray(spec.leg_dof_adr)
        jdof = np.concatenate([leg_dof, spec.wheel_dof_adr]).astype(np.intp)
        self.joint_dofs = jdof
        self._nj, na = len(jdof), model.nu
        # cached views (valid for the life of `data`)
        self._p, self._quat, self._height = data.qpos[0:3], data.qpos[3:7], data.qpos[2:3]
        self._lin_w, self._ang_b = data.qvel[0:3], data.qvel[3:6]
        self._R = data.xmat[self.base_id].reshape(3, 3)
        # Every input of a step is gathered from one concatenation ("raw") of cached views of
        # qpos, qvel, actuator_force, xpos and site_xpos, two constants (0 and gravity), and the
        # reference points of the current row; then one take with a precomputed index.
        self._const = np.array([0.0, 0.0, 0.0, 0.0, 0.0, -1.0])
        self._ref_flat = track.ref_points.reshape(track.ref_points.shape[0], -1)
        self._parts = [data.qpos, data.qvel, data.actuator_force, data.xpos.reshape(-1),
                       data.site_xpos.reshape(-1), self._const, self._ref_flat[0]]  # fmt: skip
        o_v, o_f = model.nq, model.nq + model.nv
        o_x = o_f + model.nu
        o_s = o_x + 3 * model.nbody
        o_c = o_s + 3 * model.nsite
        o_r = o_c + 6

        def rows3(offset: int, ids: np.ndarray | list[int]) -> np.ndarray:
            return (offset + 3 * np.asarray(ids)[:, None] + np.arange(3)).ravel()

        n_look = len(track.lookahead)
        p3 = np.arange(3)
        ref_rows = np.arange(1 + n_look + 4)  # goal base, lookahead bases, goal end effectors
        # world vectors rel = A - B, rotated into the base frame in one product; rows:
        # 0 goal base - base | 1..L lookahead bases - base | goal end effectors - end effectors |
        # base velocity - 0 | thighs, calves - base | end effectors - base | gravity - 0
        a = [rows3(o_r, ref_rows), o_v + p3, rows3(o_x, links), rows3(o_s, ee_sites), o_c + 3 + p3]
        b = [np.tile(p3, 1 + n_look), rows3(o_s, ee_sites), o_c + p3, np.tile(p3, 12), o_c + p3]
        idx_a, idx_b = np.concatenate(a), np.concatenate(b)
        idx_prop = np.concatenate([np.arange(3, 7), o_v + np.arange(3, 6), leg_q, o_v + jdof])
        idx_lim = np.concatenate([leg_q, o_v + leg_dof, o_f + np.arange(12)])
        self._idx = np.concatenate([idx_prop, idx_a, idx_b, idx_lim])
        n_prop, n_vec = len(idx_prop), len(idx_a)
        self._a = slice(n_prop, n_prop + n_vec)
        self._b = slice(n_prop + n_vec, n_prop + 2 * n_vec)
        self._lim = slice(n_prop + 2 * n_vec, None)
        self._n_prop = n_prop
        r = 1 + n_look  # first goal end-effector row
        self._ee_err = slice(3 * r, 3 * (r + 4))
        self._look = slice(3, 3 * r)
        self._sim = slice(3 * (r + 4), 3 * (r + 17))  # base velocity, thighs, calves, ee
        self._ee = slice(r + 13, r + 17)
        # reward: packed layout x = [limit inputs (36) | tracked state | action | dq | dq]
        rc = cfg.reward
        self.params = rewards.RewardParams.from_config(rc)
        mid = 0.5 * (spec.joint_lower + spec.joint_upper)
        half = 0.5 * (spec.joint_upper - spec.joint_lower) * rc.soft_joint_pos_limit
        self._limit_offsets = np.concatenate([mid, np.zeros(24)])
        self._limit_thresholds = np.concatenate(
            [
                half,
                rc.soft_joint_vel_limit * spec.velocity_limit,
                rc.soft_torque_limit * spec.torque_limit,
            ]
        )
        self._limit_starts = np.array([0, 12, 24])
        width = track.track.shape[1]
        starts = [s.start for s in track.track_slices.values()]
        self._seg_starts = np.array([*starts, width, width + na, width + na + 12])
        rw = self.params.regularizer_weights.tolist()  # REGULARIZER_TERMS order
        self._reg_w = [rw[0], rw[1], rw[2] / (dt * dt), rw[3], rw[4], rw[5]]
        self._neg_k6 = (-np.delete(self.params.imitation_scales, 3)).tolist()
        self._w6 = np.delete(self.params.imitation_weights, 3).tolist()
        self._w_rot = float(self.params.imitation_weights[3])
        self._k_rot = float(self.params.imitation_scales[3])
        self._joint_starts = np.array([0, 12])
        self._zeros12 = np.zeros(12)
        self._prev_leg_vel = np.zeros(12)
        self._leg_dof = leg_dof
        self.pool_size = layouts.pool_size

    def _contact_table(
        self, model: mujoco.MjModel, spec: RobotSpec, cfg: MimicEnvConfig
    ) -> np.ndarray:
        """geom id -> 0..3 (end effector of that leg), CAT_FALL, or CAT_OTHER (the floor too)."""
        body = mujoco.mjtObj.mjOBJ_BODY
        t = cfg.termination
        fall = set()
        if t.fall_contact:
            fall |= {self.base_id} | {_id(model, body, b) for b in spec.thigh_bodies}
        if t.hip_contact:
            fall |= {_id(model, body, f"{leg}_hip") for leg in LEGS}
        lut = np.full(model.ngeom, CAT_OTHER, dtype=np.intp)
        lut[np.isin(model.geom_bodyid, sorted(fall))] = CAT_FALL
        lut[self.ee_geoms] = np.arange(4)
        return lut

    def _contacts(self) -> tuple[np.ndarray, bool]:
        """End-effector contact flags (4,) and whether a fall geom touches the ground."""
        flags = self._flags
        flags[:] = 0.0
        fell = False
        lut = self._lut
        for geom in self._data.contact.geom.ravel().tolist():  # a handful of contacts
            c = lut[geom]
            if c < 4:
                flags[c] = 1.0
            elif c == CAT_FALL:
                fell = True
        return flags, fell

    def reset(self) -> None:
        """Start a new episode: the joint-acceleration cost starts from the current velocity."""
        self._prev_leg_vel = self._data.qvel[self._leg_dof].copy()

    def evaluate(
        self,
        last_action: np.ndarray,
        dr_params: np.ndarray,
        action: np.ndarray | None = None,
        noise: np.ndarray | None = None,
        sanitize: bool = False,
    ) -> tuple[np.ndarray, dict[str, Any] | None]:
        """The observation pool and, given ``action``, the reward terms of the current state.

        Args:
            last_action: the previous action (the ``proprio/last_action`` channel when no
                ``action`` is given, and the action-rate reference otherwise).
            dr_params: normalized randomization parameters.
            action: the action just applied; ``None`` skips the reward (at reset).
            noise: added to the pool (observation noise), or ``None``.
            sanitize: replace non-finite pool entries by 0 (a diverged state).

        Returns:
            ``(pool, ev)`` where ``ev`` holds ``reward``, ``terms`` (ordered as
            :data:`rewards.TERM_NAMES`), ``errors`` (:data:`rewards.TRACKING_ERRORS`) and
            ``fell``; ``ev`` is ``None`` without ``action``.
        """
        tr = self._track
        i = tr.index
        parts = self._parts
        parts[6] = self._ref_flat[i]
        g = np.concatenate(parts)[self._idx]
        prop = g[: self._n_prop]  # quat, angular velocity (body), joint pos, joint vel
        p, R = self._p, self._R
        rel = (g[self._a] - g[self._b]).reshape(-1, 3)
        flat = (rel @ R).ravel()  # world -> base frame
        contacts, fell = self._contacts()
        pool = np.concatenate((
            prop, last_action if action is None else action, flat[0:3], tr.goal_block[i],
            flat[self._ee_err], flat[self._sim], self._height, contacts, flat[self._look],
            tr.lookahead_joint_pos[i], dr_params, flat[-3:], tr.goal_gravity[i],
        ))  # fmt: skip
        if sanitize:
            pool = np.nan_to_num(pool, nan=0.0, posinf=0.0, neginf=0.0)
        if noise is not None:
            pool += noise
        if action is None:
            return pool, None
        joints = prop[7:]
        leg_v = joints[12:24]
        x = np.concatenate((g[self._lim], joints, p, self._lin_w, R @ self._ang_b,
                            rel[self._ee].ravel(), action, leg_v, leg_v))  # fmt: skip
        y = np.concatenate((self._limit_offsets, tr.track[i], last_action, self._prev_leg_vel,
                            self._zeros12))  # fmt: skip
        d = x - y
        self._prev_leg_vel = leg_v  # a fresh array every step
        # six squared imitation errors, then sum (a - a')^2, sum (dq - dq')^2, sum dq^2
        e = np.add.reduceat(np.square(d[36:]), self._seg_starts).tolist()
        ad = np.abs(d[: 48 + self._nj])
        excess = np.maximum(ad[:36] - self._limit_thresholds, 0.0)
        hinge = np.add.reduceat(excess, self._limit_starts).tolist()
        absd = np.add.reduceat(ad[36:], self._joint_starts).tolist()
        angle = 2.0 * math.acos(min(abs(float(self._quat.dot(tr.quat[i]))), 1.0))
        exp, w, nk = math.exp, self._w6, self._neg_k6
        values = [w[0] * exp(nk[0] * e[0]), w[1] * exp(nk[1] * e[1]), w[2] * exp(nk[2] * e[2]),
                  self._w_rot * exp(-self._k_rot * angle * angle), w[3] * exp(nk[3] * e[3]),
                  w[4] * exp(nk[4] * e[4]), w[5] * exp(nk[5] * e[5])]  # fmt: skip
        rw = self._reg_w  # (action rate, joint vel, joint acc, 3 hinges)
        values += [rw[0] * e[6], rw[1] * e[8], rw[2] * e[7], rw[3] * hinge[0], rw[4] * hinge[1],
                   rw[5] * hinge[2]]  # fmt: skip
        ev = {
            "reward": sum(values),
            "terms": dict(zip(rewards.TERM_NAMES, values, strict=True)),
            "errors": {
                "E_RP": math.sqrt(e[2]), "E_RR": angle, "E_JR": absd[0] / 12,
                "E_JV": absd[1] / self._nj, "E_LV": math.sqrt(e[3]), "E_AV": math.sqrt(e[4]),
            },
            "fell": fell,
        }  # fmt: skip
        return pool, ev
