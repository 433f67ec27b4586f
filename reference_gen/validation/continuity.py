"""Structural checks of a sampled motion: a cyclic one closes, no frame jumps.

Both run in the executor, before any unit test, so every configuration (the paper's C0-C5
ablation included) refuses a motion that fails them, as it refuses a non-finite one:

* **closure** (``CYCLIC = True``): the env loops a cyclic reference with its x, y and yaw
  carried forward, so the pose at phi = 1 (the executor's last frame) must repeat the pose at
  phi = 0 once that offset is removed: base height, tilt (gravity in the base frame, which a
  turn about world z leaves unchanged at any pitch, +-90 deg included), the leg joint angles
  and the end effectors in the base frame. Wheel spin is no part of a pose (wheels roll).
* **discontinuity**: a step between neighbouring frames that stands out from the motion's own
  steps *and* implies a speed no robot of this size reaches is a jump (a piecewise function
  whose pieces do not meet, a teleport), not fast motion.

Every bound is in :data:`CLOSURE_TOLERANCE` and :data:`JUMP_BOUNDS`, with the built-in
skills' figures it was set against.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mimic_envs.ground import rotations
from mimic_envs.robots import LEGS, RobotSpec
from reference_gen.sandbox import ProgramError
from reference_gen.validation.peaks import first_peak

CLOSURE_TOLERANCE: dict[str, float] = {
    "height": 0.01,  # m: base height and each end effector in the base frame
    "angle": 0.05,  # rad (2.9 deg): base roll / pitch and each leg joint
}
"""How far phi = 1 may sit from phi = 0 in a cyclic motion. Every built-in cyclic skill (Go2
Trot and Bound; Go2-W Trot, AerialCrossover, CrabDiagonalScuttle, HandstandSkate,
HandstandWalk, WheelieRoll) closes to under 0.01 mm and 0.01 deg; 1 cm is what ordinary
motion covers in one 20 ms control step at 0.5 m/s, so a program closing within rounding
passes and a 6 cm squat that never comes back up does not."""

JUMP_BOUNDS: dict[str, float] = {
    "median_factor": 10.0,  # a jump is over 10 x the motion's median step of that quantity
    "base_speed": 10.0,  # m/s; the fastest built-in (FrontFlip) peaks at 3.1 m/s
    "base_rate": 50.0,  # rad/s; the fastest built-in (SideFlip) turns at 13.2 rad/s
    "joint_factor": 2.0,  # x a joint's velocity limit; SideFlip peaks at 1.02 x
}
"""What makes a step between neighbouring frames a discontinuity: both over
``median_factor`` x the median step of its quantity and over the speed bound. The bounds are
speeds out of the robot's reach even for one frame: a Go2-class robot's base never passes
~5 m/s (a 1 m jump takes off at 4.4 m/s), and a motor's velocity limit is its no-load speed.
Between them and the limits ``joint_speed`` gates under C7 lies fast motion, not a jump."""

_FIX_CLOSURE = "make phi=1 repeat phi=0 (x, y and yaw may advance) or set CYCLIC=False"
_FIX_JUMP = (
    "make the motion continuous: the pieces of a piecewise function must meet, and a "
    "position may not change faster than the robot can move"
)


def closure_error(
    spec: RobotSpec,
    base_pos: np.ndarray,
    base_quat: np.ndarray,
    joint_pos: np.ndarray,
    foot_world: np.ndarray,
) -> ProgramError | None:
    """The structured error of a cyclic motion whose last frame (phi = 1) does not repeat its
    first (phi = 0) after removing the per-cycle x / y / yaw offset, or ``None``.

    The message names the worst field (relative to its tolerance) and both values.
    """
    feet = base_frame_feet(base_pos, base_quat, foot_world)
    tol_h, tol_a = CLOSURE_TOLERANCE["height"], CLOSURE_TOLERANCE["angle"]
    cm, deg = f"{tol_h * 100:.0f} cm", f"{np.degrees(tol_a):.1f} deg"
    rpy0, rpy1 = rotations.quat_to_euler(base_quat[0]), rotations.quat_to_euler(base_quat[-1])
    tilt = _tilt_change(base_quat[0], base_quat[-1])
    dq = np.abs(joint_pos[-1] - joint_pos[0])
    j = first_peak(dq)
    gap = np.linalg.norm(feet[-1] - feet[0], axis=-1)
    k = first_peak(gap)
    candidates = [  # (error / tolerance, what differs, tolerance)
        (
            abs(base_pos[-1, 2] - base_pos[0, 2]) / tol_h,
            f"base height is {base_pos[-1, 2]:.3f} m at phi=1, {base_pos[0, 2]:.3f} m",
            cm,
        ),
        (
            tilt / tol_a,
            f"the base tilt differs by {np.degrees(tilt):.1f} deg (turns about z aside), roll / "
            f"pitch {np.degrees(rpy1[0]):+.1f} / {np.degrees(rpy1[1]):+.1f} deg at phi=1, "
            f"{np.degrees(rpy0[0]):+.1f} / {np.degrees(rpy0[1]):+.1f} deg",
            deg,
        ),
        (
            dq[j] / tol_a,
            f"{spec.joint_names[j]} is {joint_pos[-1, j]:+.3f} rad at phi=1, "
            f"{joint_pos[0, j]:+.3f} rad",
            deg,
        ),
        (
            gap[k] / tol_h,
            f"the {LEGS[k]} end effector (base frame) is at {_xyz(feet[-1, k])} m at phi=1, "
            f"{_xyz(feet[0, k])} m",
            cm,
        ),
    ]
    ratio, text, tolerance = max(candidates, key=lambda c: c[0])
    if ratio <= 1.0:
        return None
    return ProgramError(
        kind="not_closed",
        message=(
            f"CYCLIC is True but the pose at phi=1 does not repeat phi=0: {text} at phi=0 "
            f"(tolerance {tolerance}); the env loops the motion and would jump there every "
            f"cycle: {_FIX_CLOSURE}"
        ),
    )


@dataclass(frozen=True)
class Jump:
    """The largest jump of a sampled motion (see the module docstring)."""

    frame: int
    """The jump is between frames ``frame`` and ``frame + 1``."""
    function: str | None
    """The program function whose output jumps (``"base_position"`` ...); ``None`` for the
    joint angles, which come from more than one."""
    text: str
    """What jumps and by how much, with its bound."""


def largest_jump(
    spec: RobotSpec,
    dt: float,
    base_pos: np.ndarray,
    base_quat: np.ndarray,
    joint_pos: np.ndarray,
) -> Jump | None:
    """The largest jump between neighbouring frames (relative to its bound), or ``None``."""
    if base_pos.shape[0] < 3:
        return None
    b = JUMP_BOUNDS
    jumps: list[tuple[float, Jump]] = []  # (speed / bound, jump)
    step = np.linalg.norm(np.diff(base_pos, axis=0), axis=-1)
    k = _jump(step, step / dt, b["base_speed"])
    if k is not None:
        text = (
            f"the base moves {step[k]:.3f} m in one frame ({step[k] / dt:.1f} m/s; bound "
            f"{b['base_speed']:.0f} m/s)"
        )
        jumps.append((step[k] / dt / b["base_speed"], Jump(k, "base_position", text)))
    turn = rotations.quat_angle(base_quat[:-1], base_quat[1:])
    k = _jump(turn, turn / dt, b["base_rate"])
    if k is not None:
        text = (
            f"the base turns {np.degrees(turn[k]):.1f} deg in one frame "
            f"({turn[k] / dt:.0f} rad/s; bound {b['base_rate']:.0f} rad/s)"
        )
        jumps.append((turn[k] / dt / b["base_rate"], Jump(k, "base_orientation", text)))
    dq = np.abs(np.diff(joint_pos, axis=0))
    limit = b["joint_factor"] * np.asarray(spec.velocity_limit, float)
    for j in range(dq.shape[1]):
        k = _jump(dq[:, j], dq[:, j] / dt, limit[j])
        if k is not None:
            text = (
                f"{spec.joint_names[j]} moves {dq[k, j]:.3f} rad in one frame "
                f"({dq[k, j] / dt:.0f} rad/s; bound {b['joint_factor']:g} x its "
                f"{spec.velocity_limit[j]:.1f} rad/s limit)"
            )
            jumps.append((dq[k, j] / dt / limit[j], Jump(k, None, text)))
    if not jumps:
        return None
    return max(jumps, key=lambda x: x[0])[1]


def discontinuity_error(
    spec: RobotSpec,
    phases: np.ndarray,
    dt: float,
    base_pos: np.ndarray,
    base_quat: np.ndarray,
    joint_pos: np.ndarray,
) -> ProgramError | None:
    """The structured error of :func:`largest_jump`, naming the field, the frames and the
    size, or ``None``."""
    jump = largest_jump(spec, dt, base_pos, base_quat, joint_pos)
    if jump is None:
        return None
    k = jump.frame
    return ProgramError(
        kind="discontinuity",
        function=jump.function,
        message=(
            f"the motion jumps between frames {k} and {k + 1} (phi {phases[k]:.3f} -> "
            f"{phases[k + 1]:.3f}): {jump.text}, over {JUMP_BOUNDS['median_factor']:.0f} x "
            f"its median step; {_FIX_JUMP}"
        ),
    )


def base_frame_feet(
    base_pos: np.ndarray, base_quat: np.ndarray, foot_world: np.ndarray
) -> np.ndarray:
    """(N, 4, 3) end-effector points in the base frame from their world positions, m."""
    quat = np.broadcast_to(base_quat[:, None, :], foot_world.shape[:-1] + (4,))
    return rotations.quat_rotate_inverse(quat, foot_world - base_pos[:, None, :])


def _jump(step: np.ndarray, speed: np.ndarray, bound: float) -> int | None:
    """Index of the largest step that is over ``median_factor`` x the median step and whose
    speed is over ``bound``, or ``None``."""
    big = (step > JUMP_BOUNDS["median_factor"] * np.median(step)) & (speed > bound)
    if not big.any():
        return None
    return int(np.argmax(np.where(big, step, -np.inf)))


def _tilt_change(q0: np.ndarray, q1: np.ndarray) -> float:
    """Angle (rad) between the gravity directions in the base frame at ``q0`` and ``q1``: the
    smallest rotation left once any turn about world z is removed (the env carries the cycle's
    yaw forward, as :attr:`Reference.cycle_offset`), and zero exactly when the two differ by
    such a turn. Unlike a heading difference it is defined at pitch +-90 deg too."""
    g0, g1 = rotations.projected_gravity(q0), rotations.projected_gravity(q1)
    return float(np.arctan2(np.linalg.norm(np.cross(g0, g1)), np.dot(g0, g1)))


def _xyz(v: np.ndarray) -> str:
    return "(" + ", ".join(f"{c:+.3f}" for c in v) + ")"
