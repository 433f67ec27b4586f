"""The kinematic executor: trajectory-program output -> :class:`~mimic_envs.references.Reference`.

No physics is simulated (paper: "we do not perform any physics simulation"). The executor

1. samples the program at T+1 phases ``phi_t = t / T`` (in the sandbox; the last frame is
   phi = 1; by default one frame per control step of the envs, at least 150:
   :func:`default_frames`) and refuses a program that defines both ``foot_positions`` and
   ``joint_positions``, or ``wheel_velocities`` for a robot without wheels,
2. turns base-frame foot positions into joint angles with the exact analytic leg IK
   (:mod:`mimic_envs.robots.kinematics`) unless the program gave joint angles,
3. runs MuJoCo forward kinematics (``mj_kinematics``) for the world-frame end-effector points
   and refuses a motion that jumps between neighbouring frames or, when ``CYCLIC``, does not
   close (:mod:`reference_gen.validation.continuity`),
4. on Go2-W, when the program omits ``wheel_velocities``, derives them for the wheels near the
   ground so that each rolls without slipping along its rolling direction (axle motion and
   calf pitch included; :func:`reference_gen.validation.slip.rolling_wheel_velocities`); wheels
   in the air get 0,
5. derives the contact flags: an end effector is in contact when its lowest point is within
   the contact tolerance (1.5 cm) of the floor **and** it is planted, its contact point
   sliding at most 0.1 m/s (a wheel's along its rolling direction;
   :mod:`reference_gen.validation.slip`),

and returns the reference with its provenance in ``meta`` (``meta["wheel_velocity_source"]``
says whether the program gave the wheel speeds or the executor derived them).
"""

from __future__ import annotations

import datetime as _dt
import os
import sys
import threading
import time
import warnings
from dataclasses import dataclass, field

import mujoco
import numpy as np

from mimic_envs.envs.config import SimConfig
from mimic_envs.ground import rotations
from mimic_envs.references import Reference
from mimic_envs.robots import LEGS, RobotSpec
from mimic_envs.robots import load as load_robot
from mimic_envs.robots.kinematics import leg_ik
from reference_gen.sandbox import (
    ProgramError,
    ProgramOutput,
    SandboxLimits,
    SandboxResult,
    run_program,
)
from reference_gen.validation.continuity import closure_error, discontinuity_error
from reference_gen.validation.slip import (
    contact_kinematics,
    planted_contacts,
    rolling_wheels,
)
from reference_gen.validation.unit_tests import UnitTestSettings, clearance_from_arrays

MIN_FRAMES = 150
"""Fewest keyframes (T + 1) a program is sampled at by default (:func:`default_frames`)."""
_PACKAGE_DIR = os.path.dirname(os.path.dirname(os.path.realpath(__file__))) + os.sep
"""``reference_gen``'s folder: its frames are skipped when a warning names the caller."""
IK_TOLERANCE = 0.01
"""A foot target further than this (m) from what the leg can reach is an error."""


@dataclass
class ExecutionResult:
    """Reference built from a program, or the error that stopped it, with stage timings."""

    reference: Reference | None
    error: ProgramError | None
    timings_ms: dict[str, float] = field(default_factory=dict)


class _FKModel(threading.local):
    """One MjModel / MjData pair per robot and thread (forward kinematics only)."""

    def __init__(self) -> None:
        self.pairs: dict[str, tuple[mujoco.MjModel, mujoco.MjData, np.ndarray]] = {}

    def get(self, spec: RobotSpec) -> tuple[mujoco.MjModel, mujoco.MjData, np.ndarray]:
        if spec.name not in self.pairs:
            model = spec.compile_model()
            site_ids = np.array(
                [
                    mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, s)
                    for s in spec.end_effector_sites
                ]
            )
            self.pairs[spec.name] = (model, mujoco.MjData(model), site_ids)
        return self.pairs[spec.name]


_FK = _FKModel()


def forward_kinematics(
    spec: RobotSpec, base_pos: np.ndarray, base_quat: np.ndarray, joint_pos: np.ndarray
) -> np.ndarray:
    """World-frame end-effector points (N, 4, 3) from MuJoCo kinematics (no physics)."""
    model, data, sites = _FK.get(spec)
    out = np.empty((base_pos.shape[0], 4, 3))
    qpos = np.array(spec.home_qpos)
    for t in range(base_pos.shape[0]):
        qpos[0:3] = base_pos[t]
        qpos[3:7] = base_quat[t]
        qpos[spec.leg_qpos_adr] = joint_pos[t]
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        out[t] = data.site_xpos[sites]
    return out


def control_dt(spec: RobotSpec) -> float:
    """The envs' control period for ``spec``, s: its model's timestep x the default
    ``SimConfig.frame_skip`` (0.004 s x 5 = 20 ms, 50 Hz), as the env computes it."""
    model, _, _ = _FK.get(spec)
    return float(model.opt.timestep) * SimConfig().frame_skip


def frames_per_control_step(duration_s: float, spec: RobotSpec) -> int:
    """Frames (T + 1) that give one sample per control step of a ``duration_s`` motion.

    The env plays a reference in ``n = round(duration_s / control_dt)`` control steps
    (:class:`mimic_envs.envs.reference_track.ReferenceTrack`); ``n + 1`` frames put a sample
    on each of them.
    """
    return max(1, round(duration_s / control_dt(spec))) + 1


def default_frames(duration_s: float, spec: RobotSpec) -> int:
    """Frames a program of ``duration_s`` seconds is sampled at unless told: one per control
    step, at least :data:`MIN_FRAMES` (a 4 s motion: 201)."""
    return max(MIN_FRAMES, frames_per_control_step(duration_s, spec))


def warn_if_coarse(frames: int, duration_s: float, spec: RobotSpec) -> None:
    """One-line ``UserWarning`` when ``frames`` samples the motion more coarsely than the env
    plays it (it interpolates between samples, and the unit tests see only the samples)."""
    minimum = frames_per_control_step(duration_s, spec)
    if frames < minimum:
        step_ms = control_dt(spec) * 1e3
        warnings.warn(
            f"{frames} frames sample the {duration_s:g} s motion every "
            f"{duration_s / (frames - 1) * 1e3:.4g} ms, coarser than the envs' {step_ms:g} ms "
            f"control step (the unit tests see only the samples): use at least {minimum} "
            f"frames (left out, frames defaults to {default_frames(duration_s, spec)})",
            UserWarning,
            stacklevel=_caller_stacklevel(),
        )


def _caller_stacklevel() -> int:
    """``stacklevel`` for a ``warnings.warn`` in the function calling this one that names the
    first caller outside ``reference_gen`` (the user's ``execute_program`` or
    ``check_program`` line, however deep the package's own calls go). Python 3.12's
    ``skip_file_prefixes`` does this; 3.11 has no such argument."""
    level, frame = 1, sys._getframe(1)
    while frame is not None and os.path.realpath(frame.f_code.co_filename).startswith(_PACKAGE_DIR):
        level, frame = level + 1, frame.f_back
    return level


def build_reference(
    output: ProgramOutput,
    spec: RobotSpec,
    *,
    skill: str = "Custom",
    meta: dict | None = None,
    settings: UnitTestSettings | None = None,
    timings_ms: dict[str, float] | None = None,
) -> tuple[Reference | None, ProgramError | None]:
    """Turn sampled program output into a reference (IK + FK + contacts)."""
    timings = timings_ms if timings_ms is not None else {}
    s = settings or UnitTestSettings()
    contract_error = _contract_error(output, spec)
    if contract_error is not None:
        return None, contract_error
    t0 = time.perf_counter()
    base_quat = rotations.quat_from_euler(output.base_orientation)
    if output.joint_positions is not None:
        joint_pos = np.asarray(output.joint_positions, dtype=float)
        ik_error = None
    else:
        ik = leg_ik(spec, output.foot_positions)
        joint_pos = ik.joint_pos
        bad = ik.error > IK_TOLERANCE
        ik_error = None
        if bad.any():
            frames, legs = np.nonzero(bad)
            worst = float(ik.error.max())
            leg_names = sorted({LEGS[k] for k in legs}, key=LEGS.index)
            reach = spec.thigh_length + np.hypot(spec.calf_length, spec.foot_offset_x)
            ik_error = ProgramError(
                kind="unreachable",
                function="foot_positions",
                message=(
                    f"inverse kinematics cannot reach the foot_positions of {', '.join(leg_names)} "
                    f"at {len(set(frames.tolist()))} frame(s) (first at phase "
                    f"{output.phases[frames[0]]:.3f}); the worst target is {worst:.3f} m out of "
                    f"reach. Each foot must stay within {reach:.3f} m of its thigh joint and "
                    f"keep |y - hip_y| >= {abs(spec.thigh_offsets_y[0]):.4f} m sideways "
                    "(hip joints at x = +-0.1934, y = +-0.0465 in the base frame)"
                ),
            )
    timings["ik"] = (time.perf_counter() - t0) * 1e3
    if ik_error is not None:
        return None, ik_error
    t0 = time.perf_counter()
    base_pos = np.asarray(output.base_position, dtype=float)
    foot_world = forward_kinematics(spec, base_pos, base_quat, joint_pos)
    timings["fk"] = (time.perf_counter() - t0) * 1e3
    dt = float(output.duration) / (base_pos.shape[0] - 1)
    shape_error = discontinuity_error(spec, output.phases, dt, base_pos, base_quat, joint_pos)
    if shape_error is None and output.cyclic:
        shape_error = closure_error(spec, base_pos, base_quat, joint_pos, foot_world)
    if shape_error is not None:
        return None, shape_error
    full_meta = {
        "robot": spec.name,
        "skill": skill,
        "duration_s": float(output.duration),
        "cyclic": bool(output.cyclic),
        "aerial": bool(output.aerial),
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    }
    if spec.has_wheels:
        given = output.wheel_velocities is not None
        full_meta["wheel_velocity_source"] = "program" if given else "derived: rolling, no slip"
    full_meta.update(meta or {})
    t0 = time.perf_counter()
    clearance = clearance_from_arrays(spec, foot_world, joint_pos, base_quat)
    low = clearance <= s.contact_tolerance
    wheel = output.wheel_velocities if spec.has_wheels else None
    if spec.has_wheels and wheel is None:
        wheel = np.zeros((base_pos.shape[0], spec.num_wheels))
    arrays = {
        "base_pos": base_pos,
        "base_quat": base_quat,
        "joint_pos": joint_pos,
        "foot_pos": foot_world,
        "meta": full_meta,
    }
    # A first pass with height-only flags gives the finite-difference rates the reference
    # itself will derive; the contact flags (and derived wheel speeds) come from them.
    ref = Reference(wheel_vel=wheel, contacts=low, **arrays)
    if spec.has_wheels and output.wheel_velocities is None:
        wheel = rolling_wheels(spec, ref, low)
    kin = contact_kinematics(
        spec,
        clearance=clearance,
        joint_pos=ref.joint_pos,
        base_quat=ref.base_quat,
        base_ang_vel=ref.base_ang_vel,
        joint_vel=ref.joint_vel,
        foot_vel=ref.foot_vel,
        wheel_vel=wheel,
        cyclic=ref.cyclic,
    )
    contacts = planted_contacts(kin, s.contact_tolerance, s.planted_speed)
    ref = Reference(wheel_vel=wheel, contacts=contacts, **arrays)
    timings["contacts"] = (time.perf_counter() - t0) * 1e3
    return ref, None


def _contract_error(output: ProgramOutput, spec: RobotSpec) -> ProgramError | None:
    """A program that defines what its robot cannot use, or two ways to place the legs."""
    if output.joint_positions is not None and output.foot_positions is not None:
        return ProgramError(
            kind="ambiguous_legs",
            function="joint_positions",
            message=(
                "the program defines both foot_positions and joint_positions; define only one "
                "of them (the executor would otherwise have to pick one and ignore the other)"
            ),
        )
    if output.wheel_velocities is not None and not spec.has_wheels:
        return ProgramError(
            kind="wrong_robot",
            function="wheel_velocities",
            message=(
                f"the program defines wheel_velocities but {spec.name} has no wheels: remove "
                "wheel_velocities (a program meant for the wheeled Go2-W is checked with "
                "`mimic check PROGRAM --robot go2w`)"
            ),
        )
    return None


def execute_program(
    source: str,
    robot: str | RobotSpec,
    *,
    frames: int | None = None,
    skill: str = "Custom",
    aerial: bool | None = None,
    meta: dict | None = None,
    limits: SandboxLimits | None = None,
) -> ExecutionResult:
    """Run a trajectory program in the sandbox and build its reference.

    Args:
        source: the program's Python source.
        robot: ``"go2"``, ``"go2w"`` or a spec.
        frames: number of keyframes T+1 (>= 2); None: :func:`default_frames` of the
            program's ``DURATION`` (one per control step, at least 150). Fewer than one per
            control step is allowed, with a one-line ``UserWarning``.
        skill: CamelCase skill name stored in ``meta``.
        aerial: override the program's ``AERIAL`` constant.
        meta: extra provenance merged into ``meta`` (prompt, generator, ...).
        limits: sandbox limits.
    """
    spec = robot if isinstance(robot, RobotSpec) else load_robot(robot)
    if frames is not None and frames < 2:
        raise ValueError(f"frames must be >= 2, got {frames}")
    t_start = time.perf_counter()
    sandbox_limits = limits or SandboxLimits()
    result = _sample_program(source, frames or MIN_FRAMES, sandbox_limits)
    if frames is None and result.output is not None:
        # DURATION is known once the program ran; a longer motion is sampled again, finer
        frames = default_frames(result.output.duration, spec)
        if frames > result.output.phases.shape[0]:
            result = _sample_program(source, frames, sandbox_limits)
    elif frames is not None and result.output is not None:
        warn_if_coarse(frames, result.output.duration, spec)
    timings = dict(result.timings_ms)
    timings["sandbox"] = (time.perf_counter() - t_start) * 1e3  # start-up (if cold) + round trip
    if result.error is not None or result.output is None:
        timings["total"] = (time.perf_counter() - t_start) * 1e3
        return ExecutionResult(None, result.error, timings)
    output = result.output
    frames = output.phases.shape[0]
    if aerial is not None:
        output = ProgramOutput(**{**output.__dict__, "aerial": bool(aerial)})
    full_meta = {"program": source, "frames": frames}
    full_meta.update(meta or {})
    ref, err = build_reference(output, spec, skill=skill, meta=full_meta, timings_ms=timings)
    timings["total"] = (time.perf_counter() - t_start) * 1e3
    return ExecutionResult(ref, err, timings)


def _sample_program(source: str, frames: int, limits: SandboxLimits) -> SandboxResult:
    """The program sampled at ``frames`` phases evenly spaced over [0, 1]."""
    phases = np.linspace(0.0, 1.0, frames)
    # wheel_velocities is sampled on Go2 too, so a Go2-W program run on Go2 is refused
    return run_program(source, phases, limits=limits, wheels=True)
