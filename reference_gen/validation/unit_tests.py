"""Task-agnostic unit tests of a reference trajectory (paper, "Task-Agnostic Unit Tests").

Each test maps a reference to a scalar reward and a verdict (the numbers are the defaults of
:class:`UnitTestSettings`, the one place they are set; the agents' prompts and the keyframe
editor's failing frames are built from it):

==================== =============== ==================================================
name                 value           passes when
==================== =============== ==================================================
base_height          +1 / -1         every frame's base height is in [0.1 m, 2 h_stand]
joint_limits         -N_violated     no leg joint leaves its range (N = joints violating)
feet_air_time        +1 / -1         non-aerial: >= 1 foot on the ground in >= 50 % of
                                     the frames (aerial skills: skipped, +1)
ground_penetration   [-1, +1]        no end effector sinks > 1 cm into the ground;
                                     otherwise -(max feet penetrating at once) / 4,
                                     so all four feet penetrating scores -1
==================== =============== ==================================================

The aggregate score is the sum of the active tests' values; a reference passes when every
active test passes. Configurations of the paper's ablation (table "Unit Test Ablation"):
C0 none, C1 base height, C2 + joint limits, C3 + feet air time, C4 + ground penetration
(default), C5 = C4 + skill-specific tests proposed by an LLM (passed in as ``extra_tests``).

Beyond the paper (:mod:`reference_gen.validation.physical_tests`): C6 = C4 + ``foot_slip`` and
``wheel_slip``; C7 = C6 + ``joint_speed`` and ``dynamic_plausibility`` (inverse dynamics,
:mod:`reference_gen.validation.plausibility`). These four are computed under every configuration and
reported in ``report.figures`` when the configuration does not gate on them, so C0-C5 decide
exactly as the paper's.

Contact flags (used by ``feet_air_time``, stored in every reference): an end effector is in
contact when its lowest point is within ``contact_tolerance`` of the ground and it is planted,
its contact point sliding at most ``planted_speed`` (a wheel: along its rolling direction;
:mod:`reference_gen.validation.slip`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

from mimic_envs.references import Reference
from mimic_envs.robots import LEGS, RobotSpec
from mimic_envs.robots import load as load_robot
from reference_gen.validation import physical_tests
from reference_gen.validation.plausibility import inverse_dynamics
from reference_gen.validation.report import TestResult, UnitTestReport
from reference_gen.validation.report import frame_list as _frames
from reference_gen.validation.settings import (
    CONFIGS,
    DEFAULT_CONFIG,
    EXTRA_TEST_NAMES,
    UnitTestSettings,
)
from reference_gen.validation.slip import (
    ContactKinematics,
    contact_kinematics,
    planted_contacts,
    wheel_axes,
)

ExtraTest = Callable[[Reference], TestResult]
"""A skill-specific test (C5): takes the reference, returns a :class:`TestResult`."""


def end_effector_clearance(reference: Reference, spec: RobotSpec) -> np.ndarray:
    """(T+1, 4) height of each end effector's lowest point above the ground plane z = 0, m."""
    return clearance_from_arrays(spec, reference.foot_pos, reference.joint_pos, reference.base_quat)


def clearance_from_arrays(
    spec: RobotSpec, foot_pos: np.ndarray, joint_pos: np.ndarray, base_quat: np.ndarray
) -> np.ndarray:
    """(N, 4) lowest-point height of each end effector above z = 0, m.

    Go2: foot-sphere centre minus its radius. Go2-W: the lowest point of the wheel disc, whose
    spin axis is the calf's y axis (base rotation times the hip abduction; thigh and knee turn
    about that same axis, so they do not tilt the wheel).
    """
    centre_z = foot_pos[..., 2]
    r = spec.end_effector_radius
    if not spec.has_wheels:
        return centre_z - r
    nz = wheel_axes(spec, joint_pos, base_quat)[..., 2]
    return centre_z - r * np.sqrt(np.clip(1.0 - nz**2, 0.0, 1.0))


def base_height_violations(
    ref: Reference, spec: RobotSpec, s: UnitTestSettings
) -> tuple[np.ndarray, np.ndarray]:
    """(T+1,) masks of the frames whose base is below ``min_base_height`` and above
    ``max_height_factor`` x the standing height."""
    z = ref.base_pos[:, 2]
    return z < s.min_base_height, z > s.max_height_factor * spec.standing_height


def joint_limit_violations(ref: Reference, spec: RobotSpec, s: UnitTestSettings) -> np.ndarray:
    """(T+1, 12) mask of the leg joint angles outside their range (plus ``joint_tolerance``)."""
    q = ref.joint_pos
    return (q < spec.joint_lower - s.joint_tolerance) | (q > spec.joint_upper + s.joint_tolerance)


def penetrating(clearance: np.ndarray, s: UnitTestSettings) -> np.ndarray:
    """(T+1, 4) mask of the end effectors deeper than ``penetration_tolerance`` below z = 0."""
    return clearance < -s.penetration_tolerance


def air_time_fails(ref: Reference, s: UnitTestSettings, contacts: np.ndarray) -> bool:
    """Whether ``feet_air_time`` fails: a non-aerial skill with an end effector in contact in
    fewer than ``min_contact_fraction`` of its frames."""
    return (not ref.aerial) and float(contacts.any(axis=1).mean()) < s.min_contact_fraction


def check_base_height(ref: Reference, spec: RobotSpec, s: UnitTestSettings) -> TestResult:
    """+1 when the base stays within [min_base_height, max_height_factor x standing height] in
    every frame, else -1."""
    z = ref.base_pos[:, 2]
    hi = s.max_height_factor * spec.standing_height
    low_mask, high_mask = base_height_violations(ref, spec, s)
    low, high = np.flatnonzero(low_mask), np.flatnonzero(high_mask)
    if low.size == 0 and high.size == 0:
        return TestResult(
            1.0,
            True,
            f"base height within [{s.min_base_height:.2f}, {hi:.2f}] m "
            f"(min {z.min():.3f}, max {z.max():.3f})",
        )
    parts = []
    if low.size:
        parts.append(
            f"below {s.min_base_height:.2f} m at frames {_frames(low)} (min {z.min():.3f} m)"
        )
    if high.size:
        parts.append(
            f"above {s.max_height_factor:g}x standing height {hi:.3f} m at frames "
            f"{_frames(high)} (max {z.max():.3f} m)"
        )
    return TestResult(-1.0, False, "base height " + "; ".join(parts))


def check_joint_limits(ref: Reference, spec: RobotSpec, s: UnitTestSettings) -> TestResult:
    """-N where N is the number of leg joints that leave their range in any frame."""
    q = ref.joint_pos
    bad = joint_limit_violations(ref, spec, s)
    joints = np.flatnonzero(bad.any(axis=0))
    if joints.size == 0:
        return TestResult(0.0, True, "all 12 leg joints within their ranges")
    parts = []
    for j in joints[:4]:
        frames = np.flatnonzero(bad[:, j])
        worst = np.max(np.maximum(spec.joint_lower[j] - q[:, j], q[:, j] - spec.joint_upper[j]))
        parts.append(
            f"{spec.joint_names[j]} (range {spec.joint_lower[j]:+.3f}..{spec.joint_upper[j]:+.3f}, "
            f"off by up to {worst:.3f} rad at frames {_frames(frames, 3)})"
        )
    more = f" and {joints.size - 4} more" if joints.size > 4 else ""
    return TestResult(
        -float(joints.size),
        False,
        f"{joints.size} joint(s) violate their limits: " + "; ".join(parts) + more,
    )


def check_feet_air_time(
    ref: Reference, spec: RobotSpec, s: UnitTestSettings, contacts: np.ndarray
) -> TestResult:
    """Non-aerial skills: +1 when >= 1 end effector is in contact in at least
    ``min_contact_fraction`` of the frames, else -1."""
    grounded = contacts.any(axis=1)
    frac = float(grounded.mean())
    if ref.aerial:
        return TestResult(
            1.0, True, f"skipped: aerial skill (a foot is down in {frac:.0%} of frames)"
        )
    if not air_time_fails(ref, s, contacts):
        return TestResult(1.0, True, f"at least one foot on the ground in {frac:.0%} of frames")
    airborne = np.flatnonzero(~grounded)
    return TestResult(
        -1.0,
        False,
        f"no end effector in contact in {1 - frac:.0%} of frames ({_frames(airborne)}); a "
        f"non-aerial skill needs one down and planted in at least {s.min_contact_fraction:.0%} "
        "(lower the body or feet, stop the feet sliding, or declare AERIAL = True if the skill "
        "has flight phases)",
    )


def check_ground_penetration(
    ref: Reference, spec: RobotSpec, s: UnitTestSettings, clearance: np.ndarray
) -> TestResult:
    """+1 without penetration; else -(max end effectors penetrating at once) / 4, in [-1, -0.25]."""
    pen = penetrating(clearance, s)
    count = pen.sum(axis=1)
    if not count.any():
        return TestResult(
            1.0,
            True,
            f"no end effector below the ground by more than "
            f"{s.penetration_tolerance * 100:.0f} cm (lowest {clearance.min():+.3f} m)",
        )
    worst = int(count.max())
    frames = np.flatnonzero(count > 0)
    legs = [LEGS[k] for k in np.flatnonzero(pen.any(axis=0))]
    return TestResult(
        -worst / 4.0,
        False,
        f"{'all four' if worst == 4 else worst} end effector(s) penetrate the ground at once; "
        f"{', '.join(legs)} sink up to {-clearance.min():.3f} m below z = 0 at frames "
        f"{_frames(frames)} (keep the foot's lowest point at z >= 0)",
    )


def run_unit_tests(
    reference: Reference,
    config: str = DEFAULT_CONFIG,
    *,
    spec: RobotSpec | None = None,
    settings: UnitTestSettings | None = None,
    extra_tests: Mapping[str, ExtraTest] | None = None,
) -> UnitTestReport:
    """Run the tests of ``config`` (C0-C7) on a reference and aggregate them.

    Every test of every configuration is computed; those ``config`` gates on go into
    ``report.tests`` (and decide ``passed`` and ``score``), the checks beyond the paper that it
    does not gate on into ``report.figures``. The paper's tests a configuration leaves out are
    not computed.

    Args:
        reference: the reference to check.
        config: ``"C0"`` ... ``"C7"`` (paper ablation C0-C5; C6 / C7 ours); C4 is the default.
        spec: robot spec (loaded from ``reference.robot`` when None).
        settings: test thresholds.
        extra_tests: skill-specific tests, run only under C5.

    Raises:
        ValueError: unknown configuration name, or a ``spec`` of another robot than the
            reference's.
    """
    if config not in CONFIGS:
        raise ValueError(
            f"unknown unit-test configuration {config!r}; choose one of {', '.join(CONFIGS)}"
        )
    spec = spec or load_robot(reference.robot)
    if spec.name != reference.robot:
        raise ValueError(
            f"the reference {reference.skill!r} is for robot {reference.robot!r}, the spec for "
            f"{spec.name!r}; pass spec=robots.load({reference.robot!r}) or leave spec out"
        )
    s = settings or UnitTestSettings()
    kin = reference_contact_kinematics(reference, spec)
    clearance = kin.clearance
    contacts = planted_contacts(kin, s.contact_tolerance, s.planted_speed)
    run = {
        "base_height": lambda: check_base_height(reference, spec, s),
        "joint_limits": lambda: check_joint_limits(reference, spec, s),
        "feet_air_time": lambda: check_feet_air_time(reference, spec, s, contacts),
        "ground_penetration": lambda: check_ground_penetration(reference, spec, s, clearance),
        "foot_slip": lambda: physical_tests.check_foot_slip(reference, spec, s, kin),
        "wheel_slip": lambda: physical_tests.check_wheel_slip(reference, spec, s, kin),
        "joint_speed": lambda: physical_tests.check_joint_speed(reference, spec, s),
        "dynamic_plausibility": lambda: physical_tests.check_dynamic_plausibility(
            reference,
            spec,
            s,
            inverse_dynamics(reference, spec, contacts),
            contacts,
            clearance <= s.contact_tolerance,
        ),
    }
    tests = {name: run[name]() for name in CONFIGS[config]}
    figures = {name: run[name]() for name in EXTRA_TEST_NAMES if name not in tests}
    if config == "C5" and extra_tests:
        for name, fn in extra_tests.items():
            try:
                tests[name] = fn(reference)
            except Exception as exc:  # a broken LLM-proposed test must not sink the run
                tests[name] = TestResult(
                    -1.0, False, f"skill test raised {type(exc).__name__}: {exc}"
                )
    passed = all(t.passed for t in tests.values())
    score = float(sum(t.value for t in tests.values()))
    return UnitTestReport(
        passed=passed,
        score=score,
        config=config,
        tests=tests,
        reference=reference,
        figures=figures,
    )


def reference_contact_kinematics(reference: Reference, spec: RobotSpec) -> ContactKinematics:
    """Clearance and contact-point slip speeds of a reference's end effectors, every frame."""
    return contact_kinematics(
        spec,
        clearance=end_effector_clearance(reference, spec),
        joint_pos=reference.joint_pos,
        base_quat=reference.base_quat,
        base_ang_vel=reference.base_ang_vel,
        joint_vel=reference.joint_vel,
        foot_vel=reference.foot_vel,
        wheel_vel=reference.wheel_vel if spec.has_wheels else None,
        cyclic=reference.cyclic,
    )


def contact_flags(
    reference: Reference, spec: RobotSpec | None = None, settings: UnitTestSettings | None = None
) -> np.ndarray:
    """(T+1, 4) contact flags of a reference by the rule in the module docstring."""
    spec = spec or load_robot(reference.robot)
    s = settings or UnitTestSettings()
    kin = reference_contact_kinematics(reference, spec)
    return planted_contacts(kin, s.contact_tolerance, s.planted_speed)


def frame_violations(
    reference: Reference,
    config: str = DEFAULT_CONFIG,
    *,
    spec: RobotSpec | None = None,
    settings: UnitTestSettings | None = None,
) -> dict[str, np.ndarray]:
    """(T+1,) mask of the frames where each per-frame test of ``config`` is violated.

    The same rules and thresholds as the tests themselves (the keyframe editor highlights
    these frames). ``feet_air_time`` is a whole-motion test: its mask is the frames without an
    end effector in contact, and only when the test fails. The tests beyond the paper have no
    per-frame mask here (their messages name their frames).
    """
    if config not in CONFIGS:
        raise ValueError(
            f"unknown unit-test configuration {config!r}; choose one of {', '.join(CONFIGS)}"
        )
    spec = spec or load_robot(reference.robot)
    s = settings or UnitTestSettings()
    active = CONFIGS[config]
    masks: dict[str, np.ndarray] = {}
    if "base_height" in active:
        low, high = base_height_violations(reference, spec, s)
        masks["base_height"] = low | high
    if "joint_limits" in active:
        masks["joint_limits"] = joint_limit_violations(reference, spec, s).any(axis=1)
    if "feet_air_time" in active:
        contacts = contact_flags(reference, spec, s)
        airborne = ~contacts.any(axis=1)
        fails = air_time_fails(reference, s, contacts)
        masks["feet_air_time"] = airborne if fails else np.zeros_like(airborne)
    if "ground_penetration" in active:
        clearance = end_effector_clearance(reference, spec)
        masks["ground_penetration"] = penetrating(clearance, s).any(axis=1)
    return masks
