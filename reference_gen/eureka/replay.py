"""Rollouts without a policy: a kinematic replay of a reference, and standing still.

:func:`reference_replay` plays a reference at the control rate, as the env plays it: one pass
is ``n = round(duration_s / dt)`` control steps (phases ``i / n``; the reference's velocities are
scaled by ``duration_s / (n dt)`` when the duration is not a whole number of steps); a cyclic
reference repeats, each cycle moved by the reference's root offset
(:meth:`~mimic_envs.references.Reference.cycle_transform`). Base pose, joint angles, wheel
velocities, end effectors and contacts come from the reference frames, velocities from the
Reference's own derived velocities; torques and actions are zero (no policy and no dynamics
made the motion). The rows are those of the env's own
:class:`~mimic_envs.envs.reference_track.ReferenceTrack`, so a replay sees exactly what the env
compares a policy with. :func:`standing_still` holds the default pose at the standing height for the
same number of steps. Task fitness functions and the hand-written reward programs are tested
on the pair: a skill's own reference must score above standing still.
"""

from __future__ import annotations

import math

import numpy as np

from mimic_envs.envs.reference_track import ReferenceTrack
from mimic_envs.ground import rotations
from mimic_envs.references import Reference
from mimic_envs.robots import RobotSpec
from mimic_envs.robots import load as load_spec
from mimic_envs.robots.kinematics import leg_fk
from reference_gen.eureka.rollout import Rollout

__all__ = [
    "CONTROL_DT",
    "MIN_CYCLIC_SECONDS",
    "reference_replay",
    "replay_pair",
    "replay_steps",
    "standing_still",
]

CONTROL_DT = 0.02
"""The envs' control period, s (50 Hz)."""

MIN_CYCLIC_SECONDS = 2.0
"""A cyclic reference is replayed for whole cycles covering at least this long, s."""


def _pass_steps(reference: Reference, dt: float) -> int:
    return max(1, round(reference.duration_s / dt))


def replay_steps(reference: Reference, dt: float = CONTROL_DT, cycles: int | None = None) -> int:
    """Control steps of a replay: one pass plus its last frame (non-cyclic), or whole cycles
    covering :data:`MIN_CYCLIC_SECONDS` (cyclic; ``cycles`` overrides)."""
    n = _pass_steps(reference, dt)
    if not reference.cyclic:
        return n + 1
    if cycles is None:
        cycles = max(1, math.ceil(MIN_CYCLIC_SECONDS / (n * dt) - 1e-9))
    return n * int(cycles)


def reference_replay(
    reference: Reference,
    *,
    dt: float = CONTROL_DT,
    cycles: int | None = None,
    spec: RobotSpec | None = None,
) -> Rollout:
    """Replay ``reference`` kinematically at the control rate: a (T, 1, ...) rollout.

    Args:
        reference: the reference (``mimic_envs.references.load(robot, skill)``).
        dt: control period, s.
        cycles: cycles of a cyclic reference (default: enough to cover
            :data:`MIN_CYCLIC_SECONDS`); ignored for non-cyclic ones, which play once and end
            on their last frame.
        spec: the robot spec (loaded from ``reference.robot`` when omitted).
    """
    spec = spec or load_spec(reference.robot)
    n = _pass_steps(reference, dt)
    steps = replay_steps(reference, dt, cycles)
    # the env's own resampling: rows past one pass are the next cycles (cyclic) or the last
    # frame (non-cyclic), so a lookahead of `steps` rows covers the whole replay
    track = ReferenceTrack(reference, spec, dt, lookahead=(max(1, steps - n),))

    def rows(a: np.ndarray) -> np.ndarray:
        return np.array(a[:steps])

    # world frame of every row, cycle shifts included (each row looked up as if one robot)
    world = track.world(np.arange(steps), np.zeros(steps), np.zeros((steps, 3)))
    quat, lin, ang = world["quat"], world["lin_vel"], world["ang_vel"]
    nw = spec.num_wheels
    zeros_a = np.zeros((steps, 12 + nw))

    def robot_axis(a: np.ndarray) -> np.ndarray:
        return np.asarray(a)[:, None]

    return Rollout(
        base_pos=robot_axis(world["pos"]),
        base_quat=robot_axis(quat),
        base_lin_vel=robot_axis(lin),
        base_ang_vel=robot_axis(ang),
        base_lin_vel_b=robot_axis(rotations.quat_rotate_inverse(quat, lin)),
        base_ang_vel_b=robot_axis(rotations.quat_rotate_inverse(quat, ang)),
        projected_gravity=robot_axis(rotations.projected_gravity(quat)),
        joint_pos=robot_axis(rows(track.joint_pos)),
        joint_vel=robot_axis(rows(track.joint_vel[:, :12])),
        joint_torque=robot_axis(np.zeros((steps, 12))),
        default_joint_pos=robot_axis(np.broadcast_to(spec.default_pose, (steps, 12))),
        wheel_vel=robot_axis(rows(track.wheel_vel)),
        ee_pos=robot_axis(world["pos"][:, None, :] + world["ee_rel"]),
        ee_pos_b=robot_axis(rows(track.ee_pos_body)),
        contacts=robot_axis(rows(track.contacts)),
        action=robot_axis(zeros_a),
        prev_action=robot_axis(zeros_a),
        time=robot_axis(np.arange(steps) * dt),
        phase=robot_axis(rows(track.phase)),
        dt=dt,
        robot=spec.name,
        skill=reference.skill,
        label="reference replay",
    )


def standing_still(
    spec: RobotSpec,
    steps: int,
    *,
    dt: float = CONTROL_DT,
    duration_s: float | None = None,
    cyclic: bool = True,
    skill: str = "",
) -> Rollout:
    """The default pose held at the standing height, all end effectors down: a (T, 1, ...)
    rollout, the baseline every skill's reference must beat.

    The base stands at the world origin facing +x, at :attr:`RobotSpec.standing_height` (the
    kinematic height with the end effectors on the ground). ``phase`` runs as the skill's clock
    (``time / duration_s``, wrapped when ``cyclic``, else held at 1) so that a reward or fitness
    that reads the phase sees the same clock as in the replay; without ``duration_s`` it is 0.
    """
    if steps < 1:
        raise ValueError(f"standing_still needs at least one step, got {steps}")
    nw = spec.num_wheels
    time = np.arange(steps) * dt
    if duration_s:
        phase = (time / duration_s) % 1.0 if cyclic else np.minimum(time / duration_s, 1.0)
    else:
        phase = np.zeros(steps)
    pos = np.tile([0.0, 0.0, spec.standing_height], (steps, 1))
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (steps, 1))
    ee_b = np.broadcast_to(leg_fk(spec, spec.default_pose), (steps, 4, 3))
    zeros3 = np.zeros((steps, 3))
    zeros_a = np.zeros((steps, 12 + nw))

    def robot_axis(a: np.ndarray) -> np.ndarray:
        return np.asarray(a)[:, None]

    return Rollout(
        base_pos=robot_axis(pos),
        base_quat=robot_axis(quat),
        base_lin_vel=robot_axis(zeros3),
        base_ang_vel=robot_axis(zeros3),
        base_lin_vel_b=robot_axis(zeros3),
        base_ang_vel_b=robot_axis(zeros3),
        projected_gravity=robot_axis(rotations.projected_gravity(quat)),
        joint_pos=robot_axis(np.broadcast_to(spec.default_pose, (steps, 12))),
        joint_vel=robot_axis(np.zeros((steps, 12))),
        joint_torque=robot_axis(np.zeros((steps, 12))),
        default_joint_pos=robot_axis(np.broadcast_to(spec.default_pose, (steps, 12))),
        wheel_vel=robot_axis(np.zeros((steps, nw))),
        ee_pos=robot_axis(pos[:, None, :] + ee_b),
        ee_pos_b=robot_axis(ee_b),
        contacts=robot_axis(np.ones((steps, 4), dtype=bool)),
        action=robot_axis(zeros_a),
        prev_action=robot_axis(zeros_a),
        time=robot_axis(time),
        phase=robot_axis(phase),
        dt=dt,
        robot=spec.name,
        skill=skill,
        label="standing still",
    )


def replay_pair(reference: Reference, *, dt: float = CONTROL_DT) -> tuple[Rollout, Rollout]:
    """(reference replay, standing still of the same length and phase clock)."""
    replay = reference_replay(reference, dt=dt)
    stand = standing_still(
        load_spec(reference.robot),
        replay.num_steps,
        dt=dt,
        duration_s=_pass_steps(reference, dt) * dt,
        cyclic=reference.cyclic,
        skill=reference.skill,
    )
    return replay, stand
