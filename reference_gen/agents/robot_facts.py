"""The robot description given to the agents: the spec plus the facts a program needs.

:func:`robot_context` is :meth:`RobotSpec.describe` followed by the geometry and conventions
a trajectory program depends on, every number read from the robot's spec and MuJoCo model:
the thigh joints' offset from the hip joints, the leg reach as the executor's inverse
kinematics really treats it, where a wheel touches the ground when the hip abduction tilts it,
and the sign conventions.
"""

from __future__ import annotations

import math
from functools import cache

import mujoco
import numpy as np

from mimic_envs.robots import LEGS, RobotSpec
from mimic_envs.robots import load as load_robot
from mimic_envs.robots.kinematics import leg_fk
from reference_gen.validation.executor import IK_TOLERANCE as IK_SLACK


def _fmt3(p: np.ndarray) -> str:
    return f"({p[0]:+.4f}, {p[1]:+.4f}, {p[2]:+.4f})"


@cache
def _wheel_geometry(robot: str) -> tuple[float, float]:
    """(outboard offset of the tyre centre from the axle point, tyre half-width), m."""
    model = load_robot(robot).compile_model()
    gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{LEGS[0]}_wheel")
    return abs(float(model.geom_pos[gid][1])), float(model.geom_size[gid][1])


def _reach_lines(spec: RobotSpec) -> list[str]:
    l1 = spec.thigh_length
    l2 = float(np.hypot(spec.calf_length, spec.foot_offset_x))
    knee_min, knee_max = -float(spec.joint_upper[2]), -float(spec.joint_lower[2])  # bend angles
    reach_max = math.sqrt(l1 * l1 + l2 * l2 + 2 * l1 * l2 * math.cos(knee_min))
    reach_min = math.sqrt(l1 * l1 + l2 * l2 + 2 * l1 * l2 * math.cos(knee_max))
    straight = l1 + l2
    d = abs(float(spec.thigh_offsets_y[0]))
    return [
        f"- Leg reach: the distance from the thigh joint to the end-effector point, in the leg's "
        f"plane, must stay between {reach_min:.3f} m (knee folded to its limit) and "
        f"{reach_max:.3f} m (the knee cannot straighten beyond a {math.degrees(knee_min):.0f} "
        "deg bend). Keep a margin of about 0.02 m from both.",
        "- What the inverse kinematics does with a target outside that range (it never moves "
        f"the target): between {reach_max:.3f} m and the straight-leg length {straight:.3f} m "
        "it solves the target exactly with the knee straighter than its limit, and closer than "
        f"{reach_min:.3f} m with the knee folded past its limit, so the calf joint leaves its "
        "range in those frames (a joint-limit violation on the calf, not a reach error); up to "
        f"{IK_SLACK * 100:.0f} cm beyond {straight:.3f} m it stretches the leg straight towards "
        "the target and stops short of it (calf out of range again); further than "
        f"{IK_SLACK * 100:.0f} cm beyond {straight:.3f} m, or more than {IK_SLACK * 100:.0f} cm "
        f"closer than {d:.4f} m to the hip's x axis (below), execution fails with an "
        "`unreachable` error naming the legs, the first phase and the distance.",
        f"- Seen along the body axis (in the base frame's y-z plane), the end-effector point "
        f"stays at least {d:.4f} m from its hip joint's x axis, because the thigh joint sits "
        f"{d:.4f} m out from it: at zero abduction a foot below its hip is at y = "
        f"+-{abs(float(spec.hip_offsets[0, 1]) + d):.3f} m from the centreline.",
    ]


def _wheel_lines(spec: RobotSpec) -> list[str]:
    r = spec.end_effector_radius
    outboard, half_width = _wheel_geometry(spec.name)
    high = outboard - half_width  # tilted outward: the inner rim is lowest, the tyre sits higher
    low = outboard + half_width  # tilted inward: the outer rim is lowest, the tyre sits lower
    examples = ", ".join(f"{r * math.cos(a):.4f} m at {a:.1f} rad" for a in (0.1, 0.2, 0.3))
    return [
        f"- Wheels spin about the calf's y axis; a positive wheel velocity rolls the wheel "
        f"forward: ground speed = wheel velocity x {r:.3f} m. Limb-driven skills leave "
        "`wheel_velocities` out and use the wheels as feet: the executor turns a grounded "
        "wheel just enough to roll without slipping as its calf tilts.",
        "- A tilted wheel (where it touches the ground): the thigh and knee turn about the "
        "wheel's own spin axis, so only the hip abduction and the base's roll tilt the wheel. "
        f"The executor treats each wheel as a disc of radius {r:.3f} m centred on the "
        f"end-effector point, perpendicular to its spin axis: its lowest point is {r:.3f} x "
        "cos(tilt) below the axle, where tilt is the angle between the spin axis and the "
        "horizontal, sin(tilt) = cos(pitch) x sin(hip angle + roll) on every leg (on a level "
        f"base, tilt = |hip angle|). So a wheel touching the ground has its axle at z = {r:.3f} "
        f"x cos(tilt): {examples}; that lowest point is what the contact and penetration "
        "checks measure.",
        f"- In the physics simulation the tyre is {2 * half_width * 100:.1f} cm wide and "
        f"centred {outboard * 100:.2f} cm outboard of the end-effector point, so a tilted "
        "wheel touches on its rim edge. Swinging a wheel outward (away from the centreline) "
        f"puts the simulated tyre's lowest point {high:.4f} m x sin(tilt) above the executor's "
        f"disc ({high * math.sin(0.1) * 1000:.1f} mm at 0.1 rad); swinging it inward puts it "
        f"{low:.4f} m x sin(tilt) below ({low * math.sin(0.1) * 1000:.1f} mm at 0.1 rad, "
        f"{low * math.sin(0.2) * 1000:.0f} mm at 0.2 rad). Keep the hip abduction of wheels in "
        "contact within about 0.1 rad.",
    ]


def robot_context(spec: RobotSpec) -> str:
    """The robot description given to the agents: :meth:`RobotSpec.describe` plus the facts a
    trajectory program needs (thigh joints, nominal feet, contact height, reach and what the
    IK does beyond it, tilted wheels, sign conventions)."""
    r = spec.end_effector_radius
    feet = leg_fk(spec, spec.default_pose)
    point = "wheel axle (wheel centre)" if spec.has_wheels else "foot-sphere centre"
    d = abs(float(spec.thigh_offsets_y[0]))
    thighs = spec.hip_offsets + np.stack([np.zeros(4), spec.thigh_offsets_y, np.zeros(4)], axis=-1)
    calf_text = f"{spec.calf_length:.4f} m below the knee along the calf"
    if spec.foot_offset_x:
        calf_text += f" (and {spec.foot_offset_x:+.4f} m along the calf's x axis)"
    lines = [
        spec.describe(),
        "",
        "Facts for trajectory programs:",
        f"- Leg chain: each hip (abduction) joint turns about the base's x axis; the thigh joint "
        f"sits {d:.4f} m outward from it along the hip's y axis (no offset in x or z) and "
        "swings with the abduction. Thigh joints in the base frame at zero hip angle: "
        + ", ".join(f"{leg} {_fmt3(p)}" for leg, p in zip(LEGS, thighs, strict=True))
        + f". The knee is {spec.thigh_length:.4f} m from the thigh joint along the thigh, and "
        f"the end-effector point {calf_text}; the thigh and knee joints turn about the same "
        "axis, so the foot moves in the leg's plane through the thigh joint.",
        f"- End-effector point: the {point}; radius {r:.3f} m. It touches the ground when its "
        f"world z is {r:.3f} m"
        + (" (upright wheel; see the tilted wheel below)." if spec.has_wheels else "."),
        f"- Default standing pose: base level at z = {spec.standing_height:.3f} m; end effectors "
        "in the base frame: "
        + ", ".join(f"{leg} {_fmt3(p)}" for leg, p in zip(LEGS, feet, strict=True))
        + f". With a level base at height h, a grounded end effector has base-frame z = "
        f"{r:.3f} - h.",
        *_reach_lines(spec),
        "- Sign conventions: a positive thigh angle swings the foot backward; calf angles are "
        "always negative (the knee bends backward); a positive hip angle moves the foot to the "
        "left (+y) on every leg (outward for left legs, inward for right legs). The rear thighs "
        f"cannot swing forward past {np.degrees(-spec.joint_lower[7]):.0f} deg from vertical, the "
        f"front ones past {np.degrees(-spec.joint_lower[1]):.0f} deg.",
        "- Keep joint speeds below the velocity limits above: fast motions need a long enough "
        "DURATION.",
    ]
    if spec.has_wheels:
        lines.extend(_wheel_lines(spec))
    return "\n".join(lines)
