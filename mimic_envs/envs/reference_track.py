"""`ReferenceTrack`: a reference resampled once at the control rate, read by row for N robots.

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

World-frame arrays are stored for cycle 0; :meth:`ReferenceTrack.world` moves the rows of
many robots, each in its own cycle, at once. Body-frame and joint arrays do not depend on the
cycle. The track holds no playback state: each robot's row and cycle live in the env core.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from mimic_envs.ground import rotations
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
        yaw_m, t_m = reference.cycle_transforms(np.arange(int(cycle.max()) + 1))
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
        self._quat0 = quat0
        self._vectors0 = np.concatenate([pos0[:, None], lin0[:, None], ang0[:, None], ee_rel0],
                                        axis=1)  # fmt: skip
        self.lookahead = np.asarray(lookahead, dtype=int)
        self.goal_step = goal_step

    # ------------------------------------------------------------------------ lookups
    def cycle_moves(self, count: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The moves of cycles 0 .. count - 1 as tables indexed by cycle: yaw (C,), shift
        (C, 3) and their :meth:`cycle_matrices` (C, 3, 3), (C, 4, 4)."""
        return self.moves_of_cycles(np.arange(count))

    def moves_of_cycles(
        self, cycles: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`cycle_moves` of any cycle numbers (C,), negative too: yaw, shift, ``Rz^T``,
        ``Lz^T`` (:meth:`Reference.cycle_transforms`: the same cost for any cycle)."""
        yaw, shift = self.reference.cycle_transforms(cycles)
        return (yaw, shift, *self.cycle_matrices(yaw))

    @staticmethod
    def cycle_matrices(yaw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The moves by ``Rz(yaw)`` (N,) as right-multiplied matrices: ``v @ Rz^T`` (N, 3, 3)
        rotates row vectors, ``q @ Lz^T`` (N, 4, 4) is the quaternion product ``qz * q``."""
        c, s = np.cos(yaw), np.sin(yaw)
        ch, sh = np.cos(0.5 * yaw), np.sin(0.5 * yaw)
        z, o = np.zeros_like(c), np.ones_like(c)
        rz_t = np.stack([c, s, z, -s, c, z, z, z, o], axis=-1).reshape(-1, 3, 3)
        lz_t = np.stack([ch, z, z, sh, z, ch, sh, z, z, -sh, ch, z, -sh, z, z, ch],
                        axis=-1).reshape(-1, 4, 4)  # fmt: skip
        return rz_t, lz_t

    def world(self, rows: np.ndarray, yaw: np.ndarray, shift: np.ndarray) -> dict[str, np.ndarray]:
        """World-frame reference at ``rows`` ((N,) or (N, K)) for robots in cycles moved by
        ``Rz(yaw)`` (N,) and ``shift`` (N, 3) from cycle 0.

        Returns ``pos``, ``lin_vel``, ``ang_vel`` (..., 3), ``quat`` (..., 4) and ``ee_rel``
        (..., 4, 3), the end effectors minus the base position.
        """
        return self.world_moved(rows, *self.cycle_matrices(yaw), shift)

    def world_moved(
        self, rows: np.ndarray, rz_t: np.ndarray, lz_t: np.ndarray, shift: np.ndarray
    ) -> dict[str, np.ndarray]:
        """:meth:`world` with the cycle moves given as :meth:`cycle_matrices` (a caller's
        table of them, looked up by cycle number: :meth:`cycle_moves`)."""
        extra = (1,) * (rows.ndim - 1)
        v = self._vectors0[rows]  # (..., 7, 3): pos, lin_vel, ang_vel, 4 end effectors
        if extra:
            rz_t = rz_t.reshape(rz_t.shape[:1] + extra + (3, 3))
            lz_t = lz_t.reshape(lz_t.shape[:1] + extra + (4, 4))
            shift = shift.reshape(shift.shape[:1] + extra + (3,))
        v = np.matmul(v, rz_t)
        quat = np.matmul(self._quat0[rows][..., None, :], lz_t)[..., 0, :]
        return {
            "pos": v[..., 0, :] + shift,
            "quat": quat,
            "lin_vel": v[..., 1, :],
            "ang_vel": v[..., 2, :],
            "ee_rel": v[..., 3:, :],
        }

    def invariant_table(self) -> tuple[np.ndarray, dict[str, slice]]:
        """The cycle-invariant columns of every row side by side, (R, F), and each one's
        slice: joint_pos, joint_vel, lin_vel_body, ang_vel_body, phase, gravity, ee_body (a
        step's reads of them are then one lookup for every robot)."""
        parts = {"joint_pos": self.joint_pos, "joint_vel": self.joint_vel,
                 "lin_vel_body": self.lin_vel_body, "ang_vel_body": self.ang_vel_body,
                 "phase": self.phase_features, "gravity": self.projected_gravity,
                 "ee_body": self.ee_pos_body.reshape(self.num_rows, -1)}  # fmt: skip
        return _side_by_side(parts, axis=1)

    def row_table(
        self, invariant: np.ndarray, moves: tuple[np.ndarray, ...]
    ) -> tuple[np.ndarray, dict[str, slice]]:
        """Every row of every cycle of ``moves`` (:meth:`cycle_moves`), ready to read: row
        ``cycle * num_rows + index`` holds the :meth:`moved_rows` of that cycle, and the
        slices of its parts. The fused step reads every row it needs (now, goal, lookahead)
        in one gather instead of moving them each step."""
        _, shift, rz_t, lz_t = moves
        c, r = len(shift), self.num_rows
        rows = np.broadcast_to(np.arange(r), (c, r))
        table, columns = self.moved_rows(invariant, rows, rz_t, lz_t, shift)
        return table.reshape(c * r, -1), columns

    def moved_rows(
        self,
        invariant: np.ndarray,
        rows: np.ndarray,
        rz_t: np.ndarray,
        lz_t: np.ndarray,
        shift: np.ndarray,
    ) -> tuple[np.ndarray, dict[str, slice]]:
        """Reference rows ``rows`` (R, K) of R robots, each moved by its own cycle's move
        (:meth:`cycle_matrices` (R, ...), shift (R, 3)), as (R, K, F): the
        :meth:`invariant_table` columns, then the world-frame vectors moved into that cycle
        (base position, linear and angular velocity, the 4 end effectors minus the base:
        7 x 3), the base quaternion (4) and the end effectors in the world (4 x 3); and the
        slices of those parts (table, vectors, quat, ee_world)."""
        w = self.world_moved(rows, rz_t, lz_t, shift)
        r, k = rows.shape
        vectors = np.concatenate(
            [w["pos"][:, :, None], w["lin_vel"][:, :, None], w["ang_vel"][:, :, None],
             w["ee_rel"]], axis=2)  # fmt: skip
        ee_world = w["ee_rel"] + w["pos"][:, :, None, :]
        parts = {"table": invariant[rows], "vectors": vectors.reshape(r, k, 21),
                 "quat": w["quat"], "ee_world": ee_world.reshape(r, k, 12)}  # fmt: skip
        return _side_by_side(parts, axis=2)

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
            k = round(check_phase(phase) * n)
            return k % n if self.cyclic else min(k, n - 1)
        if mode == "zero":
            return 0
        return int(rng.integers(0, n))


def _side_by_side(parts: dict[str, np.ndarray], axis: int) -> tuple[np.ndarray, dict[str, slice]]:
    """``parts`` concatenated along ``axis``, and each part's slice of that axis."""
    ends = np.cumsum([p.shape[axis] for p in parts.values()]).tolist()
    columns = {
        k: slice(e - p.shape[axis], e) for (k, p), e in zip(parts.items(), ends, strict=True)
    }
    return np.concatenate(list(parts.values()), axis=axis), columns


def check_phase(phase: Any) -> float:
    """The reset option ``phase`` as a float in [0, 1], or a ValueError saying what to pass."""
    real = isinstance(phase, int | float | np.integer | np.floating) and not isinstance(phase, bool)
    if not real or not 0.0 <= float(phase) <= 1.0:
        raise ValueError(
            "reset option 'phase' must be a number in [0, 1] (one start phase for every robot), "
            f"got {phase!r}"
        )
    return float(phase)


JOINT_RANGE_TOLERANCE = 1e-3
"""rad a reference's leg joint may leave its range by before :func:`warn_joint_range` warns
(the tolerance of the ``joint_limits`` unit test)."""


def warn_joint_range(reference: Reference, spec: RobotSpec) -> None:
    """Warn (once per reference and place) when leg joints of ``reference`` leave their
    range: the robot cannot follow those frames, so even ``playback_step()`` scores below the
    maximum. References from ``mimic generate`` pass this unit test; a hand-made one may not."""
    q = reference.joint_pos
    over = np.maximum(spec.joint_lower - q, q - spec.joint_upper).max(axis=0)
    bad = np.flatnonzero(over > JOINT_RANGE_TOLERANCE)
    if bad.size == 0:
        return
    worst = ", ".join(f"{spec.joint_names[j]} by {over[j]:.3f} rad" for j in bad[:3].tolist())
    more = f" and {bad.size - 3} more" if bad.size > 3 else ""
    warnings.warn(
        f"reference {reference.robot} {reference.skill}: {bad.size} leg joint(s) leave their "
        f"range ({worst}{more}); the robot cannot follow those frames (check the reference "
        "with reference_gen.run_unit_tests(reference))",
        UserWarning,
        stacklevel=3,
    )
