"""`BatchState`: everything the reward terms and observation channels read, for N robots.

Every field is an array with a leading axis of N robots. Positions and velocities are world
frame unless the name says ``_body`` (the simulated base frame) or ``goal_`` (the reference
one control step ahead, which the observation's goal block describes). ``ref_`` fields are
the reference at the current control step (what the reward compares against).

The term and channel functions take their array module from the state (``xp``: looked up
once per step with :func:`array_namespace`), so the same functions run on numpy arrays now and
could run on torch or other Python-array-API arrays from a GPU physics backend later.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import cached_property
from types import ModuleType
from typing import Any

import numpy as np

from mimic_envs.robots import LEG_JOINTS, LEGS

NUM_LEG_JOINTS = len(LEGS) * len(LEG_JOINTS)
"""Leg joints of every robot (12): the leg-joint arrays' width, wheels excluded."""


def array_namespace(x: Any) -> ModuleType:
    """The array module of ``x`` (the Python array API's ``__array_namespace__``)."""
    get = getattr(x, "__array_namespace__", None)
    if get is not None:
        return get()
    try:  # torch tensors and friends, through the array-api-compat shim when installed
        from array_api_compat import array_namespace as compat

        return compat(x)
    except ImportError:
        return np


@dataclass
class BatchState:
    """Simulated and reference state of N robots after one control step (shapes (N, ...))."""

    # ---- simulation ----
    root_pos: Any
    """(N, 3) base position, m."""
    root_quat: Any
    """(N, 4) base orientation (w, x, y, z)."""
    root_rot: Any
    """(N, 3, 3) base rotation matrix, body -> world."""
    root_lin_vel: Any
    """(N, 3) base linear velocity, m/s."""
    root_ang_vel_body: Any
    """(N, 3) base angular velocity in the base frame, rad/s (MuJoCo's free-joint qvel)."""
    root_ang_vel: Any
    """(N, 3) base angular velocity, world frame, rad/s."""
    joint_pos: Any
    """(N, 12) leg joint angles, rad."""
    joint_vel: Any
    """(N, 12 + wheels) leg joint then wheel velocities, rad/s."""
    link_pos_body: Any
    """(N, 12, 3) thigh, calf and end-effector points in the base frame, m (4 of each)."""
    ee_rel: Any
    """(N, 4, 3) end-effector points minus the base position, world frame, m."""
    contacts: Any
    """(N, 4) end-effector ground contact flags (0/1)."""
    fell: Any
    """(N,) a base or thigh geom touches the ground."""
    actuator_force: Any
    """(N, nu) actuator forces of the last physics substep, N m."""
    action: Any
    """(N, na) the action just applied (clipped), or the zero action at reset."""
    last_action: Any
    """(N, na) the action of the step before."""
    prev_leg_vel: Any
    """(N, 12) leg joint velocities one control step ago, rad/s."""
    dr_params: Any
    """(N, 7) normalized randomization parameters."""
    # ---- reference at the current step (reward targets) ----
    ref_root_pos: Any
    ref_root_quat: Any
    ref_root_lin_vel: Any
    ref_root_ang_vel: Any
    ref_joint_pos: Any
    ref_joint_vel: Any
    ref_ee_rel: Any
    """(N, 4, 3) reference end effectors minus reference base, world frame, m."""
    # ---- reference one control step ahead (the observation's goal) ----
    goal_root_pos: Any
    goal_root_quat: Any
    goal_lin_vel_body: Any
    goal_ang_vel_body: Any
    goal_joint_pos: Any
    goal_joint_vel: Any
    goal_phase: Any
    """(N, 3) phi, sin 2 pi phi, cos 2 pi phi."""
    goal_gravity: Any
    """(N, 3) gravity direction in the reference base frame."""
    goal_ee_pos: Any
    """(N, 4, 3) reference end-effector points, world frame, m."""
    goal_ee_body: Any
    """(N, 4, 3) reference end-effector points in the reference base frame, m (from the
    reference's joint angles alone: no world position or heading)."""
    look_root_pos: Any
    """(N, L, 3) reference base positions at the lookahead steps, world frame, m."""
    look_joint_pos: Any
    """(N, L, 12) reference leg joint angles at the lookahead steps, rad."""
    xp: ModuleType
    """The array module of every field (:func:`array_namespace` of the physics state)."""

    # ---- derived once per step, read by several terms ----
    @cached_property
    def joint_pos_error(self) -> Any:
        """(N, 12) leg joint angles minus the reference's, rad."""
        return self.joint_pos - self.ref_joint_pos

    @cached_property
    def joint_vel_error(self) -> Any:
        """(N, 12 + wheels) joint velocities minus the reference's, rad/s."""
        return self.joint_vel - self.ref_joint_vel

    @cached_property
    def leg_vel(self) -> Any:
        """(N, 12) leg joint velocities (``joint_vel`` without the wheels), rad/s."""
        return self.joint_vel[:, :NUM_LEG_JOINTS]

    @cached_property
    def ee_pos_body(self) -> Any:
        """(N, 4, 3) end-effector points in the base frame (the last 4 rows of
        ``link_pos_body``), m."""
        return self.link_pos_body[:, 2 * len(LEGS) :]

    @cached_property
    def leg_torque(self) -> Any:
        """(N, 12) leg actuator forces (actuators are legs first, then wheels), N m."""
        return self.actuator_force[:, :NUM_LEG_JOINTS]

    @cached_property
    def base_height(self) -> Any:
        """(N, 1) base height above the floor (the base position's z), m."""
        return self.root_pos[:, 2:3]

    @property
    def num_envs(self) -> int:
        """N."""
        return int(self.root_pos.shape[0])

    def to_body(self, world_vectors: Any) -> Any:
        """World-frame vectors (N, K, 3) in the base frame: ``R^T v`` for each robot."""
        return self.xp.matmul(world_vectors, self.root_rot)


def field_shapes(s: BatchState) -> dict[str, tuple[int, ...]]:
    """Every field of ``s`` (``xp`` aside) -> its shape without the leading N axis."""
    return {
        f.name: tuple(np.shape(getattr(s, f.name))[1:])
        for f in dataclasses.fields(s)
        if f.name != "xp"
    }


_MAGNITUDES = np.array([0.01, 1.0, 30.0, 100.0])


def random_state(
    shapes: dict[str, tuple[int, ...]], num_envs: int, rng: np.random.Generator
) -> BatchState:
    """A numpy state of ``num_envs`` robots with every field of :func:`field_shapes` random.

    For checks that compare two computations of the same values: entries are normal draws
    times magnitudes from 0.01 to 100 (so that the soft-limit hinges are crossed, and small
    and large values both occur), quaternions are unit, ``contacts`` 0/1 and ``fell`` bool.
    """
    fields: dict[str, Any] = {}
    for name, shape in shapes.items():
        size = (num_envs, *shape)
        fields[name] = rng.normal(size=size) * rng.choice(_MAGNITUDES, size=size)
        if name.endswith("_quat"):
            q = fields[name]
            fields[name] = q / np.linalg.norm(q, axis=-1, keepdims=True)
    fields["contacts"] = (fields["contacts"] > 0).astype(float)
    fields["fell"] = fields["fell"] > 0
    return BatchState(**fields, xp=np)
