"""Physical plausibility of a kinematic reference from MuJoCo inverse dynamics (beyond the paper).

A kinematic reference says where every body is in every frame; inverse dynamics says what it
would take to move the robot that way. For each frame, with ``qpos`` from the frame and
``qvel`` / ``qacc`` by central finite differences at the reference's frame rate (the same
differences :class:`~mimic_envs.references.Reference` derives its velocities with),
``mujoco.mj_inverse`` gives the generalised force ``M(q) qacc + c(q, qvel)`` (gravity,
Coriolis, joint damping) that the motion needs. The robot's motors can supply it on the 12 leg
joints and the wheels, but the six coordinates of the free root joint can only be pushed by
the ground, through the end effectors that the reference marks in contact. Whatever the
contacts cannot supply is the **root residual**: the "hand of God" wrench that a DeepMimic
tracker without it would have to fake.

Contacts. At each end effector in contact (the reference's contact flags: low and planted),
a force acts at the contact point (the foot sphere's or wheel disc's lowest point) inside a
friction cone of the model's friction coefficient (0.8, the feet's and wheels' ``friction``),
approximated by a four-sided pyramid. The forces are chosen to minimise the root residual, with
a small quadratic penalty on their size, as MuJoCo's soft-constraint regulariser does: a
unilateral, frictional, slightly soft contact. (MuJoCo's own soft contacts in ``mj_inverse``
compute the contact force from the contact's penetration depth and velocity; a kinematic
reference puts planted feet exactly at the ground with no penetration, so they would carry
no load at all and a standing robot would need its whole weight from outside. The allocation
above is the force those contacts can carry.) The contact forces then load the joints: joint
torque = ``qfrc_inverse`` minus the contact forces' generalised force on that joint.

Figures per frame: the residual force and torque, combined as
``sqrt(|F|^2 + (|T| / L)^2) / (m g)`` with ``L`` the robot's standing height (a torque of
``m g L`` is the robot's weight at a lever as long as its legs), and each joint's torque over
its limit.

Bounds of the ``dynamic_plausibility`` unit test (fields of
:class:`reference_gen.validation.unit_tests.UnitTestSettings`; it passes when all three hold):

* mean residual / weight <= 0.35, and no more than 15 % of the frames above 1.0 (a frame
  that needs more than the robot's whole weight from outside). Physics: a robot standing
  still, walking on planted feet or in ballistic flight needs no residual (0); one hovering
  with its feet off the ground needs its whole weight (1.0 in every frame). The built-in
  library sets the slack: its walking, rolling and handstand skills stay under a mean of 0.16,
  Bound under 0.32 (its front-pair and rear-pair stances cannot produce the pitch motion
  it draws exactly: two feet side by side carry no pitch torque about their own line), and
  the front flip has 11 % of its frames above 1.0, all at the push-off and the landing impact,
  where a kinematic program changes the base velocity within a few frames and the finite
  differences turn that into large accelerations.
* peak joint torque <= 3 x its motor limit: the same kinks overstate the torques (the front
  flip peaks at 2.6 x in its landing frame; every other built-in stays under 1.5 x), and a
  PD-tracking policy may lag the reference. A reference that needs more than three times a
  motor's torque is out of the robot's reach.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import mujoco
import numpy as np

from mimic_envs.ground import rotations
from mimic_envs.references import Reference
from mimic_envs.references.frame_rates import frame_rates
from mimic_envs.robots import RobotSpec
from reference_gen.validation.peaks import first_peak
from reference_gen.validation.slip import contact_arms

GRAVITY = 9.81
FRICTION = 0.8
"""Friction coefficient of the feet and wheels on the floor (the MJCF's foot/wheel geoms)."""
REGULARIZATION = 1e-4
"""Penalty on the contact forces (in units of the robot's weight), squared; keeps the
allocation unique and the forces modest, like MuJoCo's constraint regulariser."""


@dataclass(frozen=True)
class Plausibility:
    """Inverse-dynamics figures of one reference."""

    residual: np.ndarray
    """(T+1,) root residual wrench / weight, per frame (see the module docstring)."""
    residual_force: np.ndarray
    """(T+1,) norm of the residual force / weight."""
    residual_torque: np.ndarray
    """(T+1,) norm of the residual torque / (weight x standing height)."""
    joint_torque: np.ndarray
    """(T+1, 12 + wheels) joint torques the motion needs, N m (legs, then wheels)."""
    torque_ratio: np.ndarray
    """(T+1, 12 + wheels) |joint torque| / motor torque limit."""
    joint_names: tuple[str, ...]

    @property
    def mean_residual(self) -> float:
        return float(self.residual.mean())

    @property
    def peak_residual(self) -> float:
        return float(self.residual.max())

    def frames_over(self, bound: float) -> np.ndarray:
        """Indices of the frames whose residual exceeds ``bound``."""
        return np.flatnonzero(self.residual > bound)

    @property
    def peak_torque_ratio(self) -> float:
        return float(self.torque_ratio.max())

    @property
    def peak_torque_joint(self) -> str:
        return self.joint_names[first_peak(self.torque_ratio.max(axis=0))]


class _InverseModel(threading.local):
    """One MjModel / MjData per robot and thread, constraints (contacts) disabled."""

    def __init__(self) -> None:
        self.cache: dict[str, tuple[mujoco.MjModel, mujoco.MjData, np.ndarray]] = {}

    def get(self, spec: RobotSpec) -> tuple[mujoco.MjModel, mujoco.MjData, np.ndarray]:
        if spec.name not in self.cache:
            model = spec.compile_model()
            # Contacts are modelled explicitly at the reference's contacts (module docstring);
            # joint friction loss is a constraint too and is left out with them.
            model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
            names = tuple(spec.joint_names) + tuple(spec.wheel_joint_names)
            joints = np.array(
                [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in names]
            )
            self.cache[spec.name] = (model, mujoco.MjData(model), joints)
        return self.cache[spec.name]


_MODELS = _InverseModel()


def _contact_points(spec: RobotSpec, ref: Reference) -> np.ndarray:
    """(T+1, 4, 3) world position of each end effector's lowest point."""
    r = spec.end_effector_radius
    if not spec.has_wheels:
        return ref.foot_pos - np.array([0.0, 0.0, r])
    return ref.foot_pos + contact_arms(spec, ref.joint_pos, ref.base_quat)


def _generalized_state(
    spec: RobotSpec, ref: Reference, nq: int, nv: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """qpos, qvel and qacc (T+1, ...) of the reference, by central finite differences."""
    n = ref.num_frames
    qpos = np.tile(np.asarray(spec.home_qpos, float), (n, 1))
    qpos[:, 0:3] = ref.base_pos
    qpos[:, 3:7] = ref.base_quat
    qpos[:, spec.leg_qpos_adr] = ref.joint_pos
    qpos[:, spec.wheel_qpos_adr] = 0.0  # a wheel's angle does not change its dynamics
    qvel = np.zeros((n, nv))
    qvel[:, 0:3] = ref.base_lin_vel
    ang_local = rotations.quat_rotate_inverse(ref.base_quat, ref.base_ang_vel)
    qvel[:, 3:6] = ang_local
    qvel[:, spec.leg_dof_adr] = ref.joint_vel
    if spec.has_wheels:
        qvel[:, spec.wheel_dof_adr] = ref.wheel_vel
    dt = ref.dt
    cyc = ref.cyclic
    yaw = ref.cycle_offset[1] if cyc else 0.0
    qacc = np.zeros((n, nv))
    qacc[:, 0:3] = frame_rates(np.diff(ref.base_lin_vel, axis=0) / dt, cyc, yaw)
    qacc[:, 3:] = frame_rates(np.diff(qvel[:, 3:], axis=0) / dt, cyc)
    if not cyc and n > 5:
        # The end velocities are one-sided (half a frame off), which corrupts the
        # accelerations of the two end frames; the nearest interior ones stand in for them.
        qacc[:2], qacc[-2:] = qacc[2], qacc[-3]
    return qpos, qvel, qacc


def _pyramid() -> np.ndarray:
    """(4, 3) edges of the friction pyramid (unit normal force each), world frame."""
    mu = FRICTION
    return np.array([[mu, 0, 1.0], [-mu, 0, 1.0], [0, mu, 1.0], [0, -mu, 1.0]])


def inverse_dynamics(
    reference: Reference, spec: RobotSpec, contacts: np.ndarray | None = None
) -> Plausibility:
    """Root residual and joint torques of ``reference`` (module docstring), every frame.

    Args:
        reference: the kinematic reference.
        spec: its robot.
        contacts: (T+1, 4) contact flags to put forces at (default: ``reference.contacts``).
    """
    model, data, joints = _MODELS.get(spec)
    nv = model.nv
    qpos, qvel, qacc = _generalized_state(spec, reference, model.nq, nv)
    n = reference.num_frames
    need = np.empty((n, nv))
    anchors = np.empty((n, joints.size, 3))
    axes = np.empty((n, joints.size, 3))
    d_qpos, d_qvel, d_qacc = data.qpos, data.qvel, data.qacc  # views, fetched once
    d_frc, d_anchor, d_axis = data.qfrc_inverse, data.xanchor, data.xaxis
    for t in range(n):
        d_qpos[:] = qpos[t]
        d_qvel[:] = qvel[t]
        d_qacc[:] = qacc[t]
        mujoco.mj_inverse(model, data)
        need[t] = d_frc
        anchors[t] = d_anchor[joints]
        axes[t] = d_axis[joints]
    points = _contact_points(spec, reference)
    contacts = np.asarray(reference.contacts if contacts is None else contacts, bool)
    weight = spec.mass * GRAVITY
    lever = spec.standing_height
    # Generalised force of a unit force along each pyramid edge at each contact point on the
    # free joint: the force itself (world) and its moment about the base origin (base frame).
    edges = _pyramid()  # (4, 3)
    arm = points - reference.base_pos[:, None, :]  # (n, 4, 3)
    moment = np.cross(arm[:, :, None, :], edges[None, None, :, :])  # (n, 4, 4, 3)
    moment = rotations.quat_rotate_inverse(
        np.broadcast_to(reference.base_quat[:, None, None, :], moment.shape[:-1] + (4,)), moment
    )
    root = np.concatenate([np.broadcast_to(edges, moment.shape), moment / lever], axis=-1).reshape(
        n, 16, 6
    )  # rows: (leg, edge); columns in units of weight (and weight x lever)
    target = need[:, :6] / weight
    target[:, 3:] /= lever
    lam = np.zeros((n, 16))
    pattern = contacts @ np.array([1, 2, 4, 8])
    for key in np.unique(pattern[pattern > 0]):
        frames = np.flatnonzero(pattern == key)
        legs = np.flatnonzero(contacts[frames[0]])
        cols = (legs[:, None] * 4 + np.arange(4)).ravel()
        m = cols.size
        a = root[frames][:, cols]  # (f, m, 6)
        hessian = np.matmul(a, a.transpose(0, 2, 1))
        hessian[:, np.arange(m), np.arange(m)] += REGULARIZATION
        gradient = -np.einsum("fmi,fi->fm", a, target[frames])
        work, lower = np.zeros((m, m + 7)), np.zeros(m)
        x = np.zeros(m)  # warm-started from the last frame with the same contacts
        solved = np.empty((frames.size, m))
        for i in range(frames.size):
            mujoco.mju_boxQP(x, work, None, hessian[i], gradient[i], lower, None)
            solved[i] = x
        lam[np.ix_(frames, cols)] = solved
    supplied = np.einsum("tk,tki->ti", lam, root)
    rest = target - supplied
    res_f = np.linalg.norm(rest[:, 0:3], axis=1)
    res_t = np.linalg.norm(rest[:, 3:6], axis=1)
    # Joint torques: what the motion needs minus the contact forces' load on each leg joint.
    force = weight * np.einsum("tke,ei->tki", lam.reshape(n, 4, 4), edges)  # (n, 4, 3) N
    leg_of = np.concatenate([np.repeat(np.arange(4), 3), np.arange(spec.num_wheels)])
    lever_j = points[:, leg_of, :] - anchors
    load = np.einsum("tji,tji->tj", axes, np.cross(lever_j, force[:, leg_of, :]))
    act = np.concatenate([spec.leg_dof_adr, spec.wheel_dof_adr]).astype(int)
    tau = need[:, act] - load
    limits = np.concatenate(
        [spec.torque_limit, np.full(spec.num_wheels, max(spec.wheel_torque_limit, 1e-9))]
    )
    names = tuple(spec.joint_names) + tuple(spec.wheel_joint_names)
    return Plausibility(
        residual=np.hypot(res_f, res_t),
        residual_force=res_f,
        residual_torque=res_t,
        joint_torque=tau,
        torque_ratio=np.abs(tau) / limits,
        joint_names=names,
    )
