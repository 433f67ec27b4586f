"""`RobotSpec`: everything the rest of MimicAgent needs to know about a robot.

A spec is built from two sources, each authoritative for its own facts:

* the MJCF file (``go2.xml`` / ``go2w.xml``): joint names and ranges, PD gains, torque limits,
  masses, the ``home`` keyframe, the end-effector sites and contact geoms;
* the robot's constants module (``go2.py`` / ``go2w.py``): what an MJCF cannot say, such as
  motor velocity limits, link lengths for analytic inverse kinematics, and the settled
  standing height measured in simulation.

Joint order everywhere in MimicAgent (actions, references, observations) is the spec's
``joint_names``: FL, FR, RL, RR x (hip, thigh, calf). Go2-W wheels come separately, in
``wheel_joint_names`` order FL, FR, RL, RR.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

LEGS: tuple[str, ...] = ("FL", "FR", "RL", "RR")
"""Leg order used for feet, wheels, contacts and end-effector arrays."""

LEG_JOINTS: tuple[str, ...] = ("hip", "thigh", "calf")
"""Joint order within a leg."""


@dataclass(frozen=True, eq=False)
class RobotSpec:
    """Kinematic, actuator and contact description of one robot.

    All arrays are read-only. Angles in rad, lengths in m, torques in N m, velocities in rad/s.
    Leg arrays have 12 entries in ``joint_names`` order; per-leg arrays have 4 rows in
    :data:`LEGS` order.
    """

    name: str
    """Registry name: ``"go2"`` or ``"go2w"``."""
    env_name: str
    """Name used in env ids: ``"Go2"`` or ``"Go2W"``."""
    xml_path: Path
    """The MJCF file the spec was read from (the scene includes the floor)."""
    joint_names: tuple[str, ...]
    """The 12 leg joints, FL, FR, RL, RR x (hip, thigh, calf)."""
    wheel_joint_names: tuple[str, ...]
    """The 4 wheel joints (Go2-W) or none (Go2)."""
    actuator_names: tuple[str, ...]
    """Actuators, legs first in ``joint_names`` order, then the wheels."""
    joint_lower: np.ndarray
    """Lower joint limits (12,), from the MJCF joint ranges."""
    joint_upper: np.ndarray
    """Upper joint limits (12,), from the MJCF joint ranges."""
    default_pose: np.ndarray
    """Leg joint angles (12,) of the ``home`` keyframe; actions are offsets around it."""
    kp: np.ndarray
    """Proportional PD gain per leg joint (12,), N m / rad, from the position actuators."""
    kd: np.ndarray
    """Derivative PD gain per leg joint (12,), N m s / rad, from the position actuators."""
    torque_limit: np.ndarray
    """Leg motor torque limit (12,), N m (actuator ``forcerange``)."""
    velocity_limit: np.ndarray
    """Leg motor velocity limit (12,), rad/s (docs/robots.md, 1.3; not expressible in MJCF)."""
    wheel_kv: float
    """Wheel velocity-servo gain, N m s / rad (0 without wheels)."""
    wheel_torque_limit: float
    """Wheel torque limit, N m (0 without wheels)."""
    wheel_velocity_limit: float
    """Wheel velocity limit, rad/s; also the wheel actuator ``ctrlrange`` (0 without wheels)."""
    home_qpos: np.ndarray
    """Full ``qpos`` of the ``home`` keyframe (free joint + every hinge, in MuJoCo order)."""
    standing_height: float
    """Kinematic base height with the default pose and the end effectors touching flat ground."""
    settled_height: float
    """Base height after holding the default pose for 2 s under PD control (measured; sags)."""
    end_effector_sites: tuple[str, ...]
    """Sites at the end-effector points: foot-sphere centre (Go2), wheel axle (Go2-W)."""
    contact_geoms: tuple[str, ...]
    """Geoms that are allowed to touch the ground: the feet or the wheels, in LEGS order."""
    end_effector_radius: float
    """Distance from the end-effector point to the ground when touching (foot/wheel radius)."""
    base_body: str
    """Name of the floating base body."""
    thigh_bodies: tuple[str, ...]
    """Thigh bodies, in LEGS order (ground contact of these ends an episode)."""
    calf_bodies: tuple[str, ...]
    """Calf bodies, in LEGS order."""
    hip_offsets: np.ndarray
    """(4, 3) position of each hip (abduction) joint in the base frame."""
    thigh_offsets_y: np.ndarray
    """(4,) lateral offset of the thigh joint from the hip joint (+ left, - right)."""
    thigh_length: float
    """Thigh joint to knee joint, along -z of the thigh frame."""
    calf_length: float
    """Knee joint to the end-effector point, along -z of the calf frame."""
    foot_offset_x: float
    """x offset of the end-effector point in the calf frame (Go2 foot sphere: -0.002)."""
    mass: float
    """Total robot mass, kg."""
    leg_qpos_adr: np.ndarray = field(repr=False)
    """``qpos`` addresses of the 12 leg joints, in ``joint_names`` order."""
    leg_dof_adr: np.ndarray = field(repr=False)
    """``qvel`` addresses of the 12 leg joints."""
    wheel_qpos_adr: np.ndarray = field(repr=False)
    """``qpos`` addresses of the wheel joints."""
    wheel_dof_adr: np.ndarray = field(repr=False)
    """``qvel`` addresses of the wheel joints."""

    @property
    def num_joints(self) -> int:
        """Number of leg joints (12)."""
        return len(self.joint_names)

    @property
    def num_wheels(self) -> int:
        """Number of driven wheels (4 on Go2-W, 0 on Go2)."""
        return len(self.wheel_joint_names)

    @property
    def num_actuators(self) -> int:
        """Number of actuators: 12 legs + wheels."""
        return len(self.actuator_names)

    @property
    def has_wheels(self) -> bool:
        """True for the wheeled Go2-W."""
        return self.num_wheels > 0

    def compile_model(self) -> mujoco.MjModel:
        """Compile a fresh, independent ``MjModel`` of this robot and its floor scene."""
        return compile_model(self.xml_path)

    def describe(self) -> str:
        """A plain-text description of the robot (used by ``mimic info`` and the LLM planner)."""
        lines = [
            f"robot {self.name} ({self.env_name}): {self.num_joints} leg joints"
            + (f" + {self.num_wheels} driven wheels" if self.has_wheels else ""),
            f"mass {self.mass:.2f} kg; standing base height {self.standing_height:.3f} m "
            f"(kinematic), {self.settled_height:.3f} m (settled under PD)",
            f"leg geometry: thigh {self.thigh_length:.4f} m, calf {self.calf_length:.4f} m "
            f"(to the {'wheel axle' if self.has_wheels else 'foot centre'}), "
            f"end-effector radius {self.end_effector_radius:.3f} m",
            "hip joints in the base frame (x, y, z): "
            + ", ".join(
                f"{leg} ({p[0]:+.4f}, {p[1]:+.4f}, {p[2]:+.4f})"
                for leg, p in zip(LEGS, self.hip_offsets, strict=True)
            ),
            "joints (name: lower .. upper rad, default, torque N m, velocity rad/s, kp, kd):",
        ]
        for i, name in enumerate(self.joint_names):
            lines.append(
                f"  {i:2d} {name}: {self.joint_lower[i]:+.4f} .. {self.joint_upper[i]:+.4f}, "
                f"default {self.default_pose[i]:+.3f}, torque {self.torque_limit[i]:.2f}, "
                f"velocity {self.velocity_limit[i]:.2f}, kp {self.kp[i]:g}, kd {self.kd[i]:g}"
            )
        if self.has_wheels:
            lines.append(
                f"wheels {', '.join(self.wheel_joint_names)}: velocity control, kv "
                f"{self.wheel_kv:g}, torque {self.wheel_torque_limit:g} N m, velocity "
                f"{self.wheel_velocity_limit:g} rad/s (radius {self.end_effector_radius} m)"
            )
        lines.append(f"end-effector sites: {', '.join(self.end_effector_sites)}")
        return "\n".join(lines)


def compile_model(xml_path: str | Path) -> mujoco.MjModel:
    """Compile an MJCF file, turning MuJoCo's errors into ones that name the file and the fix.

    Raises:
        FileNotFoundError: the file does not exist.
        ValueError: MuJoCo could not parse or compile the file.
    """
    path = Path(xml_path)
    if not path.is_file():
        raise FileNotFoundError(
            f"robot model file not found: {path}; pass the path of an existing MJCF file "
            "(the shipped models are mimic_envs/robots/go2.xml and go2w.xml)"
        )
    try:
        return mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:  # MuJoCo raises ValueError for parse and compile errors
        detail = " ".join(str(exc).split())
        raise ValueError(
            f"robot model {path} does not compile in MuJoCo: {detail}; fix the MJCF or use the "
            "shipped mimic_envs/robots/go2.xml / go2w.xml"
        ) from None


def _ro(x: np.ndarray, dtype: type = float) -> np.ndarray:
    a = np.array(x, dtype=dtype)
    a.setflags(write=False)
    return a


def build_spec(
    *,
    name: str,
    env_name: str,
    xml_path: Path,
    velocity_limit: np.ndarray,
    settled_height: float,
    end_effector_radius: float,
    thigh_length: float,
    calf_length: float,
    foot_offset_x: float,
    contact_geoms: tuple[str, ...],
    wheel_joint_names: tuple[str, ...] = (),
) -> RobotSpec:
    """Read a robot's MJCF and combine it with the constants only its module knows."""
    model = compile_model(xml_path)
    joint_names = tuple(f"{leg}_{j}_joint" for leg in LEGS for j in LEG_JOINTS)
    all_joints = joint_names + wheel_joint_names

    def jid(n: str) -> int:
        i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)
        if i < 0:
            raise ValueError(f"robot model {xml_path} has no joint named {n!r}")
        return i

    ids = [jid(n) for n in all_joints]
    if model.nu != len(all_joints):
        raise ValueError(
            f"robot model {xml_path} has {model.nu} actuators, expected {len(all_joints)} "
            f"(one per joint in the order {', '.join(all_joints)})"
        )
    for k, j in enumerate(ids):
        if model.actuator_trnid[k, 0] != j:
            driven = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, model.actuator_trnid[k, 0])
            raise ValueError(
                f"robot model {xml_path}: actuator {k} drives joint {driven!r}, expected "
                f"{all_joints[k]!r}; actuators must follow the spec's joint order"
            )
    leg_ids = np.array(ids[:12])
    wheel_ids = np.array(ids[12:], dtype=int)
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
    if key < 0:
        raise ValueError(f"robot model {xml_path} has no 'home' keyframe")
    home = model.key_qpos[key].copy()
    data = mujoco.MjData(model)
    data.qpos[:] = home
    data.qpos[:3] = 0.0
    data.qpos[3:7] = (1.0, 0.0, 0.0, 0.0)
    mujoco.mj_kinematics(model, data)
    sites = tuple(f"{leg}_foot" for leg in LEGS)
    ee_z = np.array([data.site(s).xpos[2] for s in sites])
    base_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "base")
    hip_offsets = np.array([model.body(f"{leg}_hip").pos for leg in LEGS])
    thigh_y = np.array([model.body(f"{leg}_thigh").pos[1] for leg in LEGS])
    leg_act = np.arange(12)
    return RobotSpec(
        name=name,
        env_name=env_name,
        xml_path=Path(xml_path),
        joint_names=joint_names,
        wheel_joint_names=wheel_joint_names,
        actuator_names=tuple(model.actuator(k).name for k in range(model.nu)),
        joint_lower=_ro(model.jnt_range[leg_ids, 0]),
        joint_upper=_ro(model.jnt_range[leg_ids, 1]),
        default_pose=_ro(home[model.jnt_qposadr[leg_ids]]),
        kp=_ro(model.actuator_gainprm[leg_act, 0]),
        kd=_ro(-model.actuator_biasprm[leg_act, 2]),
        torque_limit=_ro(model.actuator_forcerange[leg_act, 1]),
        velocity_limit=_ro(velocity_limit),
        wheel_kv=float(model.actuator_gainprm[12, 0]) if len(wheel_ids) else 0.0,
        wheel_torque_limit=float(model.actuator_forcerange[12, 1]) if len(wheel_ids) else 0.0,
        wheel_velocity_limit=float(model.actuator_ctrlrange[12, 1]) if len(wheel_ids) else 0.0,
        home_qpos=_ro(home),
        standing_height=float(-ee_z.mean() + end_effector_radius),
        settled_height=settled_height,
        end_effector_sites=sites,
        contact_geoms=contact_geoms,
        end_effector_radius=end_effector_radius,
        base_body="base",
        thigh_bodies=tuple(f"{leg}_thigh" for leg in LEGS),
        calf_bodies=tuple(f"{leg}_calf" for leg in LEGS),
        hip_offsets=_ro(hip_offsets),
        thigh_offsets_y=_ro(thigh_y),
        thigh_length=thigh_length,
        calf_length=calf_length,
        foot_offset_x=foot_offset_x,
        mass=float(model.body_subtreemass[base_id]),
        leg_qpos_adr=_ro(model.jnt_qposadr[leg_ids], int),
        leg_dof_adr=_ro(model.jnt_dofadr[leg_ids], int),
        wheel_qpos_adr=_ro(model.jnt_qposadr[wheel_ids], int),
        wheel_dof_adr=_ro(model.jnt_dofadr[wheel_ids], int),
    )
