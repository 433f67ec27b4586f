"""Unit tests beyond the paper: slip, joint speed and dynamic plausibility of a reference.

========================= ============ ===================================================
name                      value        passes when
========================= ============ ===================================================
foot_slip                 +1 / -N/4    Go2: no foot within the contact height slides more
                                       than 2 cm over one contact (N = feet that do).
                                       Go2-W: no wheel slides sideways more than 2 cm
                                       beyond the scrub the body's turn explains (wheels that
                                       cannot steer scrub about the turning axis,
                                       :func:`.slip.turning_scrub`), touch-down and lift-off
                                       frames aside (:func:`touchdown_and_lift_off`)
wheel_slip                +1 / -N/4    Go2-W: no wheel within the contact height slides
                                       more than 2 cm along its rolling direction over one
                                       contact (N = wheels that do); Go2: +1 (no wheels)
joint_speed               -N           no leg joint or wheel exceeds its velocity limit
                                       (N = joints that do), from finite differences
dynamic_plausibility      +1 / -1      inverse-dynamics root residual and joint torques
                                       within bounds (:mod:`reference_gen.validation.plausibility`)
========================= ============ ===================================================

They are computed for every reference under every configuration and reported; they gate
only under C6 (``foot_slip``, ``wheel_slip``) and C7 (all four). A slide is measured over each
run of frames in which the end effector's lowest point is within the contact height (1.5 cm),
whether or not it is planted there: sliding fast that close to the ground is a skid (or a
skim, which the contact flags and the env's contact reward cannot tell from one).
"""

from __future__ import annotations

import numpy as np

from mimic_envs.references import Reference
from mimic_envs.robots import LEGS, RobotSpec
from reference_gen.validation.peaks import first_peak
from reference_gen.validation.plausibility import Plausibility
from reference_gen.validation.report import TestResult, frame_list
from reference_gen.validation.settings import UnitTestSettings
from reference_gen.validation.slip import ContactKinematics, turning_scrub

LIFT_OFF_SPEED = 0.25
"""Clearance rate, m/s, above which a Go2-W wheel in the first (last) frame of a run within
the contact height is touching down (leaving the ground): it leaves the 1.5 cm band within
60 ms. ``foot_slip`` does not count that frame's sideways speed (:func:`check_foot_slip`)."""


def _runs(mask: np.ndarray, cyclic: bool) -> list[tuple[int, np.ndarray]]:
    """(leg, frame indices) of every run of True frames per column; a cyclic reference's last
    frame is its first one again, so runs wrap around."""
    n = mask.shape[0] - 1 if cyclic else mask.shape[0]
    out = []
    for leg in range(mask.shape[1]):
        m = mask[:n, leg]
        if not m.any():
            continue
        if m.all():
            out.append((leg, np.arange(n)))
            continue
        start = int(np.argmin(m)) if cyclic else 0  # begin at a False frame so no run is cut
        order = (np.arange(n) + start) % n if cyclic else np.arange(n)
        run: list[int] = []
        for i in order:
            if m[i]:
                run.append(int(i))
            elif run:
                out.append((leg, np.array(run)))
                run = []
        if run:
            out.append((leg, np.array(run)))
    return out


def worst_slides(
    speed: np.ndarray, low: np.ndarray, dt: float, cyclic: bool
) -> list[tuple[float, int, np.ndarray]]:
    """(distance m, leg, frames) of each leg's longest slide within the contact height."""
    best: dict[int, tuple[float, int, np.ndarray]] = {}
    for leg, frames in _runs(low, cyclic):
        dist = float(np.abs(speed[frames, leg]).sum() * dt)
        if leg not in best or dist > best[leg][0]:
            best[leg] = (dist, leg, frames)
    return [best[k] for k in sorted(best)]


def _slip_result(
    kind: str,
    speed: np.ndarray,
    ref: Reference,
    low: np.ndarray,
    s: UnitTestSettings,
    *,
    fix: str = "",
) -> TestResult:
    slides = worst_slides(speed, low, ref.dt, ref.cyclic)
    per_frame = np.abs(speed) * ref.dt
    peak_frame = float(per_frame[low].max()) if low.any() else 0.0
    worst = slides[first_peak([d for d, _, _ in slides])] if slides else (0.0, 0, np.zeros(0, int))
    bad = [x for x in slides if x[0] > s.max_slip_distance]
    details = {
        "worst_slide_m": worst[0],
        "worst_leg": LEGS[worst[1]] if slides else None,
        "peak_slip_per_frame_m": peak_frame,
        "per_leg_slide_m": {LEGS[leg]: d for d, leg, _ in slides},
    }
    if not slides:
        return TestResult(1.0, True, f"no end effector near the ground: no {kind}", details)
    where = f"{LEGS[worst[1]]} at frames {frame_list(worst[2])}"
    if not bad:
        return TestResult(
            1.0,
            True,
            f"{kind} at most {worst[0] * 100:.1f} cm over one contact ({where}; bound "
            f"{s.max_slip_distance * 100:.0f} cm), peak {peak_frame * 1e3:.1f} mm/frame",
            details,
        )
    parts = [_slide_text(d, leg, f, per_frame) for d, leg, f in bad]
    return TestResult(
        -len(bad) / 4.0,
        False,
        f"{kind} over {s.max_slip_distance * 100:.0f} cm while within "
        f"{s.contact_tolerance * 100:.1f} cm of the ground: "
        + "; ".join(parts)
        + (f"; {fix}" if fix else ""),
        details,
    )


def _slide_text(dist: float, leg: int, frames: np.ndarray, per_frame: np.ndarray) -> str:
    """One slide as the failure message names it: its length, frames and fastest frame (a
    slide that is one huge frame is a jump, not a drift)."""
    k = int(frames[first_peak(per_frame[frames, leg])])
    return (
        f"{LEGS[leg]} slides {dist * 100:.1f} cm at frames {frame_list(frames, 3)} (peak "
        f"{per_frame[k, leg] * 1e3:.1f} mm/frame at frame {k})"
    )


def touchdown_and_lift_off(
    clearance: np.ndarray, low: np.ndarray, dt: float, cyclic: bool, speed: float
) -> np.ndarray:
    """(N, 4) bool: the first frame of a run of ``low`` frames where the clearance falls faster
    than ``speed`` (m/s; touch-down) and the last one where it rises faster (lift-off), by
    central differences; a cyclic reference's runs wrap around, a non-cyclic one's first and
    last frames end no run."""
    n = clearance.shape[0] - 1 if cyclic else clearance.shape[0]
    c, m = clearance[:n], low[:n]
    if cyclic:
        c_prev, c_next = np.roll(c, 1, axis=0), np.roll(c, -1, axis=0)
        m_prev, m_next = np.roll(m, 1, axis=0), np.roll(m, -1, axis=0)
    else:
        c_prev, c_next = np.concatenate([c[:1], c[:-1]]), np.concatenate([c[1:], c[-1:]])
        m_prev, m_next = np.concatenate([m[:1], m[:-1]]), np.concatenate([m[1:], m[-1:]])
    rate = (c_next - c_prev) / (2.0 * dt)
    edge = (m & ~m_prev & (rate < -speed)) | (m & ~m_next & (rate > speed))
    out = np.zeros(low.shape, bool)
    out[:n] = edge
    if cyclic:
        out[n] = out[0]
    return out


def check_foot_slip(
    ref: Reference, spec: RobotSpec, s: UnitTestSettings, kin: ContactKinematics
) -> TestResult:
    """Go2: feet must not slide over a contact; Go2-W: wheels must not slide sideways more
    than ``s.max_slip_distance`` beyond the scrub of the body's turn about its turning axis
    (:func:`.slip.turning_scrub`), over one run of frames within the contact height.

    A wheel's touch-down and lift-off frames (:func:`touchdown_and_lift_off`: the first or last
    frame of a run, its clearance falling or rising faster than :data:`LIFT_OFF_SPEED`) do not
    count: their speed is a central difference half over the airborne frame beyond, and a
    tyre coming off the ground cannot drag across it. Every other frame of the run does,
    so a sideways skid while planted (or skimming level) still fails.
    """
    low = kin.clearance <= s.contact_tolerance
    if spec.has_wheels:
        scrub = turning_scrub(
            spec,
            base_pos=ref.base_pos,
            base_quat=ref.base_quat,
            base_lin_vel=ref.base_lin_vel,
            base_ang_vel=ref.base_ang_vel,
            joint_pos=ref.joint_pos,
            foot_pos=ref.foot_pos,
            grounded=low,
        )
        sideways = np.maximum(kin.lateral - scrub, 0.0)
        leaving = touchdown_and_lift_off(kin.clearance, low, ref.dt, ref.cyclic, LIFT_OFF_SPEED)
        sideways = np.where(leaving, 0.0, sideways)
        kind = "sideways wheel slide beyond turning scrub"
        return _slip_result(kind, sideways, ref, low, s, fix=_SIDE_SLIDE_FIX)
    return _slip_result("foot slip", kin.along, ref, low, s)


_SIDE_SLIDE_FIX = (
    "fix: a planted wheel tilts about its tyre's contact point, so move its axle sideways as "
    "the hip abduction or body roll tilts it (not a fixed axle), and lift wheels straight off "
    "the ground"
)


def check_wheel_slip(
    ref: Reference, spec: RobotSpec, s: UnitTestSettings, kin: ContactKinematics
) -> TestResult:
    """Go2-W: wheels near the ground must roll, not slide, along their rolling direction."""
    if not spec.has_wheels:
        return TestResult(1.0, True, "no wheels", {"worst_slide_m": 0.0})
    low = kin.clearance <= s.contact_tolerance
    return _slip_result("along-track wheel slip", kin.along, ref, low, s)


def check_joint_speed(ref: Reference, spec: RobotSpec, s: UnitTestSettings) -> TestResult:
    """-N where N is the number of leg joints and wheels that exceed their velocity limit."""
    speed = np.abs(ref.joint_vel)
    limit = np.asarray(spec.velocity_limit, float)
    names = list(spec.joint_names)
    if spec.has_wheels:
        speed = np.concatenate([speed, np.abs(ref.wheel_vel)], axis=1)
        limit = np.concatenate([limit, np.full(spec.num_wheels, spec.wheel_velocity_limit)])
        names += list(spec.wheel_joint_names)
    ratio = speed / limit
    peak = first_peak(ratio.max(axis=0))
    details = {
        "peak_ratio": float(ratio.max()),
        "peak_joint": names[peak],
        "peak_speed": float(speed[:, peak].max()),
        "peak_limit": float(limit[peak]),
    }
    over = ratio > s.max_speed_ratio
    joints = np.flatnonzero(over.any(axis=0))
    if joints.size == 0:
        return TestResult(
            0.0,
            True,
            f"every joint within its velocity limit (peak {names[peak]} "
            f"{speed[:, peak].max():.2f} rad/s = {ratio.max():.0%} of {limit[peak]:.2f})",
            details,
        )
    parts = [
        f"{names[j]} reaches {speed[:, j].max():.2f} rad/s (limit {limit[j]:.2f}) at frames "
        f"{frame_list(np.flatnonzero(over[:, j]), 3)}"
        for j in joints[:4]
    ]
    more = f" and {joints.size - 4} more" if joints.size > 4 else ""
    return TestResult(
        -float(joints.size),
        False,
        f"{joints.size} joint(s) exceed their velocity limit: "
        + "; ".join(parts)
        + more
        + f" (speeds by finite differences at {ref.dt * 1e3:.1f} ms per frame: slow the motion "
        "down or lengthen DURATION)",
        details,
    )


def check_dynamic_plausibility(
    ref: Reference,
    spec: RobotSpec,
    s: UnitTestSettings,
    dyn: Plausibility,
    contacts: np.ndarray,
    low: np.ndarray,
) -> TestResult:
    """+1 when the inverse-dynamics root residual and joint torques are within bounds.

    Args:
        contacts: (T+1, 4) the contact flags the inverse dynamics put forces at.
        low: (T+1, 4) end effectors within the contact height (planted or not): with
            ``contacts`` they tell why a frame needs an outside force (flight, end effectors
            at the ground sliding, or more than planted contacts can push).
    """
    over = dyn.frames_over(s.peak_residual)
    allowed = int(np.floor(s.max_frames_over_fraction * ref.num_frames))
    worst = first_peak(dyn.residual)
    tmax = dyn.torque_ratio.max(axis=0)
    tj = first_peak(tmax)
    tframe = first_peak(dyn.torque_ratio[:, tj])
    details = {
        "mean_residual": dyn.mean_residual,
        "peak_residual": dyn.peak_residual,
        "peak_frame": worst,
        "frames_over": int(over.size),
        "peak_torque_ratio": float(tmax[tj]),
        "peak_torque_joint": dyn.joint_names[tj],
    }
    figures = (
        f"root residual / weight mean {dyn.mean_residual:.3f} (bound {s.max_mean_residual:.2f}), "
        f"peak {dyn.peak_residual:.2f} at frame {worst}; {over.size} frame(s) above "
        f"{s.peak_residual:.2f}{f' ({frame_list(over)})' if over.size else ''} (allowed "
        f"{allowed}); peak torque {tmax[tj]:.2f} x limit "
        f"({dyn.joint_names[tj]} at frame {tframe}, bound {s.max_torque_ratio:.1f} x)"
    )
    if 1.0 < tmax[tj] <= s.max_torque_ratio:
        details["warning"] = (
            f"needs {tmax[tj]:.1f} x {dyn.joint_names[tj]} torque at frame {tframe}: over the "
            "motor limit; a PD policy will not reproduce it"
        )
        figures += "; warning: " + details["warning"]
    problems = []
    if dyn.mean_residual > s.max_mean_residual or over.size > allowed:
        problems.append(_residual_problem(dyn, s, contacts, low))
    if tmax[tj] > s.max_torque_ratio:
        problems.append(f"{dyn.joint_names[tj]} needs {tmax[tj]:.1f} x its torque limit")
    if not problems:
        return TestResult(1.0, True, figures, details)
    return TestResult(-1.0, False, "; ".join(problems) + " -- " + figures, details)


def _residual_problem(
    dyn: Plausibility, s: UnitTestSettings, contacts: np.ndarray, low: np.ndarray
) -> str:
    """Why the motion needs an outside force on its base, by cause, with the frames of each."""
    heavy = dyn.residual > s.max_mean_residual
    planted = contacts.any(axis=1)
    near = low.any(axis=1)
    causes = []
    flight = np.flatnonzero(heavy & ~near)
    if flight.size:
        causes.append(
            f"at frames {frame_list(flight)}, in flight (no end effector within "
            f"{s.contact_tolerance * 100:.1f} cm of the ground), where the base must follow a "
            "ballistic path"
        )
    sliding = np.flatnonzero(heavy & near & ~planted)
    if sliding.size:
        causes.append(
            f"at frames {frame_list(sliding)}, where end effectors are at the ground but none is "
            f"planted (each slides faster than {s.planted_speed:g} m/s), so none can carry the "
            "robot: keep stance feet still, let wheels roll (leave wheel_velocities out)"
        )
    pushing = np.flatnonzero(heavy & planted)
    if pushing.size:
        causes.append(
            f"at frames {frame_list(pushing)}, where the end effectors in contact cannot "
            "supply it: they only push on the ground, within friction, so the base may not "
            "accelerate downward faster than gravity or sideways harder than friction allows "
            "(slow the base's accelerations there)"
        )
    return (
        f"the motion needs an outside force on the base, {dyn.mean_residual:.0%} of the "
        f"robot's weight on average; over {s.max_mean_residual:.2f} x its weight "
        + "; ".join(causes)
    )
