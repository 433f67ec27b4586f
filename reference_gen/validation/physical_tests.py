"""Unit tests beyond the paper: slip, joint speed and dynamic plausibility of a reference.

========================= ============ ===================================================
name                      value        passes when
========================= ============ ===================================================
foot_slip                 +1 / -N/4    Go2: no foot within the contact height slides more
                                       than 2 cm over one contact (N = feet that do).
                                       Go2-W: the wheels' sideways scrub is reported, never
                                       failed (skid-steer turning on four wheels needs it)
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
from reference_gen.validation.plausibility import Plausibility
from reference_gen.validation.report import TestResult, frame_list
from reference_gen.validation.settings import UnitTestSettings
from reference_gen.validation.slip import ContactKinematics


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
    gating: bool = True,
) -> TestResult:
    slides = worst_slides(speed, low, ref.dt, ref.cyclic)
    per_frame = np.abs(speed) * ref.dt
    peak_frame = float(per_frame[low].max()) if low.any() else 0.0
    worst = max(slides, default=(0.0, 0, np.zeros(0, int)))
    bad = [x for x in slides if x[0] > s.max_slip_distance] if gating else []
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
        note = "" if gating else " (reported, not failed: skid-steer turning scrubs sideways)"
        return TestResult(
            1.0,
            True,
            f"{kind} at most {worst[0] * 100:.1f} cm over one contact ({where}; bound "
            f"{s.max_slip_distance * 100:.0f} cm), peak {peak_frame * 1e3:.1f} mm/frame{note}",
            details,
        )
    parts = [
        f"{LEGS[leg]} slides {d * 100:.1f} cm at frames {frame_list(f, 3)}" for d, leg, f in bad
    ]
    return TestResult(
        -len(bad) / 4.0,
        False,
        f"{kind} over {s.max_slip_distance * 100:.0f} cm while within "
        f"{s.contact_tolerance * 100:.1f} cm of the ground: " + "; ".join(parts),
        details,
    )


def check_foot_slip(
    ref: Reference, spec: RobotSpec, s: UnitTestSettings, kin: ContactKinematics
) -> TestResult:
    """Go2: feet must not slide over a contact; Go2-W: report the wheels' sideways scrub."""
    low = kin.clearance <= s.contact_tolerance
    if spec.has_wheels:
        return _slip_result("sideways wheel scrub", kin.lateral, ref, low, s, gating=False)
    return _slip_result("foot slip", kin.along, ref, low, s)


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
    peak = int(np.argmax(ratio.max(axis=0)))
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
    ref: Reference, spec: RobotSpec, s: UnitTestSettings, dyn: Plausibility
) -> TestResult:
    """+1 when the inverse-dynamics root residual and joint torques are within bounds."""
    over = dyn.frames_over(s.peak_residual)
    allowed = int(np.floor(s.max_frames_over_fraction * ref.num_frames))
    worst = int(np.argmax(dyn.residual))
    tmax = dyn.torque_ratio.max(axis=0)
    tj = int(np.argmax(tmax))
    tframe = int(np.argmax(dyn.torque_ratio[:, tj]))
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
    problems = []
    if dyn.mean_residual > s.max_mean_residual or over.size > allowed:
        worst_frames = np.flatnonzero(dyn.residual > s.max_mean_residual)
        problems.append(
            f"the motion needs an outside force on the base, {dyn.mean_residual:.0%} of the "
            f"robot's weight on average (most at frames {frame_list(worst_frames)}): in "
            "flight the base must follow a ballistic path, and it can only be held up or "
            "pushed through end effectors planted on the ground"
        )
    if tmax[tj] > s.max_torque_ratio:
        problems.append(f"{dyn.joint_names[tj]} needs {tmax[tj]:.1f} x its torque limit")
    if not problems:
        return TestResult(1.0, True, figures, details)
    return TestResult(-1.0, False, "; ".join(problems) + " -- " + figures, details)
