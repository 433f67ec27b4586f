"""`ReferenceTrack`: a reference resampled once at the control rate, played step by step.

The env never interpolates during ``step()``: everything it compares against is a row of the
arrays built here in ``__init__``. One cycle of ``n = round(duration_s / control_dt)`` control
steps is sampled (phases ``i / n``); when ``duration_s`` is not a whole number of control steps
the motion is played ``n * control_dt / duration_s`` times slower or faster (under 2 % for
cycles of 0.5 s and more) and its velocities are scaled to match, so positions and velocities
stay consistent.

Rows past the end of the cycle are kept for the lookahead. For a cyclic reference they are
the next cycles, shifted by the reference's root offset (:attr:`Reference.cycle_offset`:
translation in x, y and a yaw rotation; the height does not accumulate); each time the
episode enters a new cycle, the world-frame arrays are shifted once more, so a trot keeps
travelling. For a non-cyclic reference rows past the end repeat the last frame.

World-frame arrays (``pos``, ``quat``, ``lin_vel``, ``ang_vel``, ``ee_pos``, ``track``) hold
the current cycle; body-frame and joint arrays do not depend on the cycle.
"""

from __future__ import annotations

import math

import numpy as np

from mimic_envs import rotations
from mimic_envs.references import Reference
from mimic_envs.robots import RobotSpec
from mimic_envs.robots.kinematics import leg_fk


class ReferenceTrack:
    """A reference at control rate, with per-cycle root offsets for cyclic motions.

    Args:
        reference: the validated reference.
        spec: the robot it was made for (used for end-effector forward kinematics).
        control_dt: seconds per control step.
        lookahead: control steps ahead of the current one for the privileged lookahead.
        goal_step: control steps ahead of the current one that the goal block describes.

    Attributes:
        num_steps: control steps in one pass of the reference, ``n``.
        time_scale: factor applied to the reference's velocities, ``duration_s / (n dt)``.
        track: ``(rows, D)`` per-row tracking vector, world frame, laid out as
            :attr:`track_slices`: joint_pos (12), joint_vel (12 + wheels), root_pos (3),
            root_lin_vel (3), root_ang_vel (3), end-effector position relative to the base (12).
    """

    def __init__(
        self,
        reference: Reference,
        spec: RobotSpec,
        control_dt: float,
        lookahead: tuple[int, ...] = (1, 5, 10),
        goal_step: int = 1,
    ) -> None:
        self.reference = reference
        self.cyclic = reference.cyclic
        n = max(1, round(reference.duration_s / control_dt))
        self.num_steps = n
        self.control_dt = control_dt
        self.time_scale = reference.duration_s / (n * control_dt)
        max_lookahead = max((*lookahead, goal_step))
        self.num_rows = n + max_lookahead + 1
        rows = np.arange(self.num_rows)
        if self.cyclic:
            local, cycle = rows % n, rows // n
        else:
            local, cycle = np.minimum(rows, n), np.zeros_like(rows)
        fr = reference.sample(np.arange(n + 1) / n)
        ts = self.time_scale
        nw = spec.num_wheels

        # ---- cycle-invariant arrays (joint space, base frame, phase) ----
        self.joint_pos = fr.joint_pos[local]
        joint_vel = fr.joint_vel * ts
        wheel_vel = fr.wheel_vel.reshape(n + 1, nw) * ts
        self.joint_vel = np.concatenate([joint_vel, wheel_vel], axis=1)[local]
        """(rows, 12 + wheels) reference leg joint velocities then wheel velocities, rad/s."""
        self.wheel_vel = wheel_vel[local]
        q_local = fr.base_quat[local]
        self.lin_vel_body = rotations.quat_rotate_inverse(q_local, fr.base_lin_vel[local] * ts)
        """(rows, 3) reference base velocity in the reference base frame, m/s."""
        self.ang_vel_body = rotations.quat_rotate_inverse(q_local, fr.base_ang_vel[local] * ts)
        """(rows, 3) reference angular velocity in the reference base frame, rad/s."""
        self.projected_gravity = rotations.projected_gravity(q_local)
        """(rows, 3) gravity direction in the reference base frame (yaw-invariant)."""
        self.ee_pos_body = leg_fk(spec, self.joint_pos)
        """(rows, 4, 3) reference end effectors in the reference base frame, m."""
        phase = np.where(local >= n, 1.0, local / n) if not self.cyclic else local / n
        self.phase = phase
        self.phase_list: list[float] = phase.tolist()
        self.phase_features = np.stack(
            [phase, np.sin(2 * np.pi * phase), np.cos(2 * np.pi * phase)], axis=1
        )
        """(rows, 3) phi, sin(2 pi phi), cos(2 pi phi)."""
        self.contacts = fr.contacts[local]

        # ---- world-frame arrays of cycle 0 (rows past one cycle already shifted) ----
        # cycle c is cycle 0 moved by Reference.cycle_transform(c): x -> Rz(yaw_c) x + t_c
        transforms = [reference.cycle_transform(c) for c in range(int(cycle.max()) + 1)]
        yaw_m = np.array([yaw for yaw, _ in transforms])
        t_m = np.array([t for _, t in transforms])
        r_rows = np.stack([rotations.rot_z(yaw_m[c]) for c in cycle])  # (rows, 3, 3)
        t_rows = t_m[cycle]
        qz_rows = rotations.quat_from_yaw(yaw_m[cycle])

        def rot(v: np.ndarray) -> np.ndarray:
            return np.einsum("rij,rj->ri", r_rows, v)

        pos0 = rot(fr.base_pos[local]) + t_rows
        quat0 = rotations.quat_mul(qz_rows, q_local)
        lin0 = rot(fr.base_lin_vel[local] * ts)
        ang0 = rot(fr.base_ang_vel[local] * ts)
        ee_rel0 = rotations.quat_rotate(quat0[:, None, :], self.ee_pos_body)  # (rows, 4, 3)
        self._world0 = {
            "pos": pos0,
            "quat": quat0,
            "lin_vel": lin0,
            "ang_vel": ang0,
            "ee_rel": ee_rel0.reshape(-1, 12),
        }
        nj = 12 + nw
        sizes = [("joint_pos", 12), ("joint_vel", nj), ("root_pos", 3), ("root_lin_vel", 3)]
        sizes += [("root_ang_vel", 3), ("end_effector", 12)]
        self.track_slices: dict[str, slice] = {}
        start = 0
        for name, size in sizes:
            self.track_slices[name] = slice(start, start + size)
            start += size
        self.track = np.empty((self.num_rows, start))
        self.track[:, :12] = self.joint_pos
        self.track[:, 12 : 12 + nj] = self.joint_vel
        self.quat = np.empty_like(quat0)
        self.ee_pos = np.empty((self.num_rows, 4, 3))
        ts_ = self.track_slices
        # views into `track` so the world-frame columns are written in place
        self.pos = self.track[:, ts_["root_pos"]]
        self.lin_vel = self.track[:, ts_["root_lin_vel"]]
        self.ang_vel = self.track[:, ts_["root_ang_vel"]]
        self.ee_rel = self.track[:, ts_["end_effector"]]
        # per-step blocks, one row per current index i (0..n): what the observation needs
        # from the reference, already laid out as the observation lays it out
        m = n + 1
        self.lookahead = np.asarray(lookahead, dtype=int)
        self._goal_rows = np.arange(m) + goal_step
        self._look_rows = np.arange(m)[:, None] + self.lookahead[None, :]
        g = self._goal_rows
        self.goal_block = np.concatenate(
            [
                np.zeros((m, 4)),
                self.lin_vel_body[g],
                self.ang_vel_body[g],
                self.joint_pos[g],
                self.joint_vel[g],
                self.phase_features[g],
            ],
            axis=1,
        )
        """(n+1, 25 + nv) per current row: reference quaternion (world), lin / ang velocity (ref
        body), joint angles, joint (+ wheel) velocities and phase features, one step ahead."""
        self.goal_gravity = self.projected_gravity[g]
        self.lookahead_joint_pos = self.joint_pos[self._look_rows].reshape(m, -1)
        self.ref_points = np.zeros((m, 1 + len(self.lookahead) + 4, 3))
        """(n+1, 1 + L + 4, 3) world points: goal base position, lookahead base positions and
        goal end-effector positions."""
        self.index = 0
        """Current row (within the current cycle for cyclic references)."""
        self.cycle = 0
        """Cycles completed since reset (cyclic references)."""
        self._yaw_c = 0.0
        self._t_c = np.zeros(3)
        self._apply_cycle()

    def _apply_cycle(self) -> None:
        """Shift the world-frame arrays by the current cycle transform (yaw_c, t_c).

        A handful of whole-array products (about 10 us), once per cycle.
        """
        if not hasattr(self, "_w0"):  # first call: keep the cycle-0 arrays
            self._build_world_views()
        c, s = math.cos(self._yaw_c), math.sin(self._yaw_c)
        rt = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])  # Rz(yaw)^T
        np.matmul(self._w0, rt, out=self._w)
        self._w[:, 0] += self._t_c
        ch, sh = math.cos(0.5 * self._yaw_c), math.sin(0.5 * self._yaw_c)
        # rows q -> qz * q with qz = (ch, 0, 0, sh), as q @ L^T
        lt = np.array([[ch, 0, 0, sh], [0, ch, sh, 0], [0, -sh, ch, 0], [-sh, 0, 0, ch]])
        np.matmul(self._quat0, lt, out=self.quat)
        np.add(self.ee_rel.reshape(-1, 4, 3), self.pos[:, None, :], out=self.ee_pos)
        self.goal_block[:, :4] = self.quat[self._goal_rows]
        np.matmul(self._ref_points0, rt, out=self.ref_points)
        self.ref_points += self._t_c

    def _build_world_views(self) -> None:
        w = self._world0
        start = self.track_slices["root_pos"].start
        # root_pos, root_lin_vel, root_ang_vel and the 4 end-effector offsets: 7 vectors a row
        self._w = self.track[:, start:].reshape(self.num_rows, 7, 3)
        self._w0 = np.concatenate(
            [w["pos"][:, None], w["lin_vel"][:, None], w["ang_vel"][:, None],
             w["ee_rel"].reshape(-1, 4, 3)], axis=1
        )  # fmt: skip
        self._quat0 = w["quat"].copy()
        ee0 = w["ee_rel"].reshape(-1, 4, 3) + w["pos"][:, None, :]
        g, k = self._goal_rows, len(self.lookahead)
        rp = np.zeros_like(self.ref_points)
        rp[:, 0] = w["pos"][g]
        rp[:, 1 : 1 + k] = w["pos"][self._look_rows]
        rp[:, 1 + k :] = ee0[g]
        self._ref_points0 = rp

    # ------------------------------------------------------------------------- playback
    def reset(self, index: int) -> None:
        """Start at row ``index`` of cycle 0."""
        if not 0 <= index < self.num_steps:
            raise ValueError(f"start index {index} outside 0..{self.num_steps - 1}")
        if self.cycle != 0:
            self.cycle, self._yaw_c, self._t_c = 0, 0.0, np.zeros(3)
            self._apply_cycle()
        self.index = int(index)

    def advance(self) -> None:
        """Move one control step on; a cyclic reference wraps into its next, shifted cycle."""
        self.index += 1
        if self.cyclic and self.index >= self.num_steps:
            self.index -= self.num_steps
            self.cycle += 1
            self._yaw_c, self._t_c = self.reference.cycle_transform(self.cycle)
            self._apply_cycle()
        elif not self.cyclic and self.index > self.num_steps:
            self.index = self.num_steps

    @property
    def at_end(self) -> bool:
        """True when a non-cyclic reference has reached its last frame."""
        return not self.cyclic and self.index >= self.num_steps

    @property
    def progress(self) -> float:
        """Phase since the episode start, in cycles (``cycle + index / n``)."""
        return self.cycle + self.index / self.num_steps

    def start_index(self, mode: str, rng: np.random.Generator, phase: float | None = None) -> int:
        """The row to start an episode at.

        Args:
            mode: ``"random"`` (uniform over the ``n`` control steps of the cycle; for a
                non-cyclic reference every frame but the last) or ``"zero"``.
            rng: the env's random generator.
            phase: an explicit start phase in [0, 1] (overrides ``mode``; nearest step).
        """
        n = self.num_steps
        if phase is not None:
            if not 0.0 <= float(phase) <= 1.0:
                raise ValueError(f"reset option 'phase' must be in [0, 1], got {phase}")
            k = round(float(phase) * n)
            return k % n if self.cyclic else min(k, n - 1)
        if mode == "zero":
            return 0
        return int(rng.integers(0, n))
