"""`StepView`: the read-only state of one control step that a reward program sees.

A reward program (:mod:`reference_gen.eureka.reward_program`) is a function
``compute_reward(s)`` of a :class:`StepView` ``s``. Every field is an array with a leading robot
axis (N, ...), so one call scores N robots at once as Eureka's batched reward functions do; under
``gym.make`` N = 1. The fields, their units and frames are listed once, in :data:`FIELDS`; the
class docstring, the checks on construction and :func:`describe` (the documentation given to the
reward-writer LLM) are all built from that table.

Conventions (those of the robot specs and the references):

* world frame: x forward at the start, y left, z up, flat ground at z = 0;
* body frame: x forward, y left, z up of the trunk;
* quaternions (w, x, y, z), rotating body-frame vectors into the world frame;
* Euler angles R = Rz(yaw) Ry(pitch) Rx(roll): positive pitch turns the nose DOWN, positive
  roll lifts the LEFT side;
* legs and end effectors FL, FR, RL, RR; leg joints FL, FR, RL, RR x (hip, thigh, calf);
* Go2-W wheels FL, FR, RL, RR; a positive wheel velocity rolls the robot forward.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from mimic_envs.robots import RobotSpec

__all__ = ["FIELDS", "FieldDoc", "StepView", "describe", "field_shape", "sample_view"]


@dataclass(frozen=True)
class FieldDoc:
    """One field of the step view: its per-robot shape, dtype, unit, frame and meaning.

    ``shape`` is the shape of one robot's entry, with ``"W"`` for the number of wheels (4 on
    Go2-W, 0 on Go2) and ``"A"`` for the action size (12 + W).
    """

    name: str
    shape: tuple[int | str, ...]
    unit: str
    frame: str
    doc: str
    dtype: str = "float"


FIELDS: tuple[FieldDoc, ...] = (
    FieldDoc("base_pos", (3,), "m", "world", "base (trunk) origin; z is its height above ground"),
    FieldDoc(
        "base_quat",
        (4,),
        "-",
        "world",
        "base orientation, unit quaternion (w, x, y, z), body->world",
    ),
    FieldDoc("base_lin_vel", (3,), "m/s", "world", "base linear velocity"),
    FieldDoc("base_ang_vel", (3,), "rad/s", "world", "base angular velocity (z: heading rate)"),
    FieldDoc("base_lin_vel_b", (3,), "m/s", "body", "base linear velocity (x fwd, y left, z up)"),
    FieldDoc(
        "base_ang_vel_b",
        (3,),
        "rad/s",
        "body",
        "base angular velocity: x roll rate (> 0 lifts the left side), y pitch rate (> 0 turns "
        "the nose down), z yaw rate (> 0 turns left)",
    ),
    FieldDoc(
        "projected_gravity",
        (3,),
        "-",
        "body",
        "unit gravity direction in the body frame: (0, 0, -1) when level; x = sin(pitch) "
        "(> 0 nose down), y < 0 when the left side is up, z > 0 when upside down",
    ),
    FieldDoc("joint_pos", (12,), "rad", "joint", "leg joint angles, FL FR RL RR x hip thigh calf"),
    FieldDoc("joint_vel", (12,), "rad/s", "joint", "leg joint velocities"),
    FieldDoc("joint_torque", (12,), "N m", "joint", "leg motor torques applied this step"),
    FieldDoc(
        "default_joint_pos",
        (12,),
        "rad",
        "joint",
        "the standing pose (leg actions are offsets around it)",
    ),
    FieldDoc(
        "wheel_vel",
        ("W",),
        "rad/s",
        "joint",
        "wheel velocities FL FR RL RR, > 0 rolls forward (Go2-W; no entries on Go2)",
    ),
    FieldDoc(
        "ee_pos",
        (4, 3),
        "m",
        "world",
        "end-effector points FL FR RL RR (Go2: foot-sphere centre; Go2-W: wheel axle); one "
        "end-effector radius above the ground when touching it",
    ),
    FieldDoc(
        "ee_pos_b",
        (4, 3),
        "m",
        "body",
        "end-effector points relative to the base origin, in body axes",
    ),
    FieldDoc("contacts", (4,), "-", "-", "end effector FL FR RL RR on the ground", dtype="bool"),
    FieldDoc(
        "action",
        ("A",),
        "-",
        "-",
        "policy action of this step in [-1, 1]: 12 leg PD-target offsets (+ 4 wheel velocity "
        "targets on Go2-W)",
    ),
    FieldDoc("prev_action", ("A",), "-", "-", "policy action of the previous step"),
    FieldDoc("time", (), "s", "-", "time since the episode started"),
    FieldDoc(
        "phase",
        (),
        "-",
        "-",
        "skill clock in [0, 1]: time / skill duration, wrapped for cyclic skills, held at 1 "
        "after the end otherwise",
    ),
)
"""Every field of :class:`StepView` except ``dt`` (a float: the control period, s)."""

_BY_NAME = {f.name: f for f in FIELDS}


def field_shape(field: FieldDoc, num_wheels: int) -> tuple[int, ...]:
    """One robot's shape of ``field`` for a robot with ``num_wheels`` wheels."""
    sizes = {"W": num_wheels, "A": 12 + num_wheels}
    return tuple(sizes[d] if isinstance(d, str) else d for d in field.shape)


def check_arrays(values: dict[str, Any], lead: int, what: str) -> tuple[dict[str, np.ndarray], int]:
    """Validate the arrays of a view (``lead`` = 1) or rollout (``lead`` = 2) and freeze them.

    Returns read-only copies and the number of wheels. Shapes must agree on the ``lead``
    leading axes; ``wheel_vel`` fixes the number of wheels (0 or 4).

    Raises:
        ValueError: a field is missing, has the wrong shape or dtype, or is not finite.
    """
    wheel = np.asarray(values["wheel_vel"])
    if wheel.ndim != lead + 1 or wheel.shape[-1] not in (0, 4):
        raise ValueError(
            f"{what}.wheel_vel must have shape (..., 0) or (..., 4), got {wheel.shape}"
        )
    num_wheels = int(wheel.shape[-1])
    out: dict[str, np.ndarray] = {}
    leading: tuple[int, ...] | None = None
    for f in FIELDS:
        arr = np.array(values[f.name], dtype=bool if f.dtype == "bool" else float)
        expected = field_shape(f, num_wheels)
        if arr.ndim != lead + len(expected) or arr.shape[lead:] != expected:
            axes = "(T, N, " if lead == 2 else "(N, "
            raise ValueError(
                f"{what}.{f.name} must have shape {axes}{', '.join(map(str, expected))}), "
                f"got {arr.shape}"
            )
        if leading is None:
            leading = arr.shape[:lead]
        elif arr.shape[:lead] != leading:
            raise ValueError(
                f"{what}.{f.name} has leading shape {arr.shape[:lead]}, but base_pos has "
                f"{leading}: every field needs the same leading axes"
            )
        if f.dtype != "bool" and not np.all(np.isfinite(arr)):
            raise ValueError(f"{what}.{f.name} has a non-finite value (NaN or inf)")
        arr.setflags(write=False)
        out[f.name] = arr
    return out, num_wheels


@dataclass(frozen=True, eq=False)
class StepView:
    """The state of one control step of N robots, read-only (every array has writeable off).

    Fields, with one robot's shape (every array has a leading robot axis N in front of it):

    ``base_pos`` (3,) m, world · ``base_quat`` (4,) (w, x, y, z), body->world ·
    ``base_lin_vel`` / ``base_ang_vel`` (3,) m/s, rad/s, world · ``base_lin_vel_b`` /
    ``base_ang_vel_b`` (3,) the same in the body frame (x fwd, y left, z up; y pitch rate > 0
    turns the nose down) · ``projected_gravity`` (3,) unit gravity in the body frame, (0, 0, -1)
    level · ``joint_pos`` / ``joint_vel`` / ``joint_torque`` (12,) rad, rad/s, N m, in the spec's
    joint order FL FR RL RR x hip thigh calf · ``default_joint_pos`` (12,) rad, the standing pose
    · ``wheel_vel`` (W,) rad/s, W = 4 on Go2-W and 0 on Go2, > 0 rolls forward · ``ee_pos`` (4, 3)
    m, world, end effectors FL FR RL RR (foot centre / wheel axle) · ``ee_pos_b`` (4, 3) m, body,
    relative to the base origin · ``contacts`` (4,) bool · ``action`` / ``prev_action`` (A,) in
    [-1, 1], A = 12 + W · ``time`` () s since the episode started · ``phase`` () in [0, 1], the
    skill clock · ``dt`` float, the control period, s (0.02 at 50 Hz).

    :data:`FIELDS` holds the same documentation as data; :func:`describe` renders it for the
    reward-writer prompt.

    Raises:
        ValueError: a field has the wrong shape or a non-finite value, the leading axes differ,
            or ``dt`` is not a positive number.
    """

    base_pos: np.ndarray
    base_quat: np.ndarray
    base_lin_vel: np.ndarray
    base_ang_vel: np.ndarray
    base_lin_vel_b: np.ndarray
    base_ang_vel_b: np.ndarray
    projected_gravity: np.ndarray
    joint_pos: np.ndarray
    joint_vel: np.ndarray
    joint_torque: np.ndarray
    default_joint_pos: np.ndarray
    wheel_vel: np.ndarray
    ee_pos: np.ndarray
    ee_pos_b: np.ndarray
    contacts: np.ndarray
    action: np.ndarray
    prev_action: np.ndarray
    time: np.ndarray
    phase: np.ndarray
    dt: float

    def __post_init__(self) -> None:
        arrays, _ = check_arrays({f.name: getattr(self, f.name) for f in FIELDS}, 1, "StepView")
        for name, arr in arrays.items():
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "dt", _check_dt(self.dt, "StepView"))

    @property
    def num_robots(self) -> int:
        """N, the length of the leading axis."""
        return int(self.base_pos.shape[0])

    @property
    def num_wheels(self) -> int:
        """4 on Go2-W, 0 on Go2."""
        return int(self.wheel_vel.shape[1])

    def arrays(self) -> dict[str, np.ndarray]:
        """Every array field by name (``dt`` excluded)."""
        return {f.name: getattr(self, f.name) for f in FIELDS}


def _check_dt(dt: Any, what: str) -> float:
    try:
        value = float(dt)
    except (TypeError, ValueError):
        value = float("nan")
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"{what}.dt must be a positive number of seconds, got {dt!r}")
    return value


def sample_view(spec: RobotSpec, num_robots: int = 4, seed: int = 0) -> StepView:
    """A plausible, varied step view (standing pose with noise) used to validate programs.

    The robots stand near the default pose at the standing height with random small
    velocities, torques and actions, half of the end effectors in contact: enough variety that
    a program's shape and finiteness problems show, with nothing degenerate (no zero quaternion,
    no exactly-zero velocity).
    """
    from mimic_envs.ground import rotations
    from mimic_envs.robots.kinematics import leg_fk

    rng = np.random.default_rng(seed)
    n, nw = num_robots, spec.num_wheels
    rpy = rng.normal(0.0, 0.1, (n, 3))
    quat = rotations.quat_from_euler(rpy)
    pos = np.column_stack(
        [
            rng.normal(0, 0.2, n),
            rng.normal(0, 0.2, n),
            spec.standing_height + rng.normal(0, 0.02, n),
        ]
    )
    lin = rng.normal(0.0, 0.3, (n, 3))
    ang = rng.normal(0.0, 0.5, (n, 3))
    joint_pos = spec.default_pose + rng.normal(0.0, 0.1, (n, 12))
    ee_b = leg_fk(spec, joint_pos)
    ee_b_rot = rotations.quat_rotate(quat[:, None, :], ee_b)
    action = rng.uniform(-0.5, 0.5, (n, 12 + nw))
    t = rng.integers(0, 100, n) * 0.02
    return StepView(
        base_pos=pos,
        base_quat=quat,
        base_lin_vel=lin,
        base_ang_vel=ang,
        base_lin_vel_b=rotations.quat_rotate_inverse(quat, lin),
        base_ang_vel_b=rotations.quat_rotate_inverse(quat, ang),
        projected_gravity=rotations.projected_gravity(quat),
        joint_pos=joint_pos,
        joint_vel=rng.normal(0.0, 1.0, (n, 12)),
        joint_torque=rng.normal(0.0, 3.0, (n, 12)),
        default_joint_pos=np.broadcast_to(spec.default_pose, (n, 12)),
        wheel_vel=rng.normal(0.0, 2.0, (n, nw)),
        ee_pos=pos[:, None, :] + ee_b_rot,
        ee_pos_b=ee_b,
        contacts=rng.random((n, 4)) < 0.5,
        action=action,
        prev_action=np.clip(action + rng.normal(0.0, 0.1, action.shape), -1, 1),
        time=t,
        phase=(t / 1.0) % 1.0,
        dt=0.02,
    )


# --------------------------------------------------------------------------- documentation


def describe(
    spec: RobotSpec | str,
    *,
    skill: str | None = None,
    duration_s: float | None = None,
    cyclic: bool | None = None,
) -> str:
    """The step-view documentation for the reward-writer prompt, pruned to what matters.

    As Eureka's ``prune_env`` keeps only the part of the environment's source a reward needs
    (the observation buffers, not the simulation code), this lists only the interface: each
    field with its shape for this robot, unit, frame and meaning, plus the conventions and the
    robot's numbers a reward needs (standing height, end-effector radius, default pose). Fields
    this robot does not have (wheels on Go2) are left out. With ``skill`` (and its duration and
    cyclicity) the phase field says how long one pass of the skill takes. ``spec`` may be a
    robot name.
    """
    if isinstance(spec, str):
        from mimic_envs.robots import load as load_spec

        spec = load_spec(spec)
    nw = spec.num_wheels
    lines = [
        f"compute_reward(s) gets a read-only step view `s` of N {spec.env_name} robots; every "
        "field is a numpy array with a leading robot axis N (shapes below include it), except "
        "`s.dt`, a float. Read fields as attributes: `s.base_lin_vel_b[:, 0]` is each robot's "
        "forward speed.",
        "Frames: world x forward at the start, y left, z up, ground at z = 0; body x forward, "
        "y left, z up. Quaternions (w, x, y, z). Euler R = Rz(yaw) Ry(pitch) Rx(roll): positive "
        "pitch turns the nose DOWN, positive roll lifts the LEFT side.",
        "",
        "Fields:",
    ]
    for f in FIELDS:
        if f.name == "wheel_vel" and nw == 0:
            continue
        shape = ", ".join(["N", *map(str, field_shape(f, nw))])
        unit = "" if f.unit == "-" else f", {f.unit}"
        frame = "" if f.frame in ("-", "joint") else f", {f.frame} frame"
        dtype = ", bool" if f.dtype == "bool" else ""
        doc = f.doc.replace(" (Go2-W; no entries on Go2)", "")
        if f.name == "phase" and skill is not None and duration_s is not None:
            kind = "cyclic: it wraps" if cyclic else "not cyclic: it stops at 1"
            doc += f" (one pass of {skill} takes {duration_s:.2f} s; {kind})"
        lines.append(f"- s.{f.name} ({shape}{unit}{frame}{dtype}): {doc}")
    lines.append("- s.dt (float, s): control period (0.02 s, 50 Hz)")
    pose = ", ".join(f"{v:+.2f}" for v in spec.default_pose[:3])
    lines += [
        "",
        f"Robot: {spec.env_name}, mass {spec.mass:.1f} kg, {spec.num_joints} leg joints"
        + (f" + {nw} driven wheels (radius {spec.end_effector_radius:.3f} m)" if nw else "")
        + f"; standing base height {spec.standing_height:.3f} m; an end effector touches the "
        f"ground when its point is {spec.end_effector_radius:.3f} m high; default leg pose "
        f"(hip, thigh, calf) = ({pose}) rad on every leg.",
    ]
    return "\n".join(lines)
