"""`Keyframe`: one posed instant of a hand-made motion, and its mirror images.

A keyframe holds the base pose in the world (position, roll / pitch / yaw with
R = Rz(yaw) Ry(pitch) Rx(roll)) and the four end-effector targets FL, FR, RL, RR in the BASE
frame (x forward, y left, z up; on Go2-W the wheel axle centre). Optional overrides: direct
leg joint angles (the feet then follow from forward kinematics), contact flags (otherwise
derived from the end effectors' height) and wheel speeds (otherwise derived as rolling).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

MIRROR_PLANES: tuple[str, ...] = ("left-right", "front-rear")
"""``"left-right"`` reflects y (FL<->FR, RL<->RR); ``"front-rear"`` reflects x (FL<->RL,
FR<->RR)."""

_SWAP = {"left-right": [1, 0, 3, 2], "front-rear": [2, 3, 0, 1]}


_SHAPE_HINT = {
    (3,): "3 values (x, y, z)",
    (4,): "4 values (FL, FR, RL, RR)",
    (12,): "12 values (FL, FR, RL, RR; each hip, thigh, calf)",
    (4, 3): "4 x 3 values (FL, FR, RL, RR; each x, y, z)",
}


def finite_array(
    x: Any, shape: tuple[int, ...], name: str, labels: str | None = None
) -> np.ndarray:
    """``x`` as a read-only float array of ``shape``.

    Raises:
        ValueError: wrong number of values (``labels`` says which are wanted, e.g.
            ``"x, y, yaw"``), or a NaN / infinite one; the message names ``name``.
    """
    try:
        a = np.array(x, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numbers, got {x!r}") from None
    if a.size != int(np.prod(shape)):
        n = int(np.prod(shape))
        want = f"{n} values ({labels})" if labels else _SHAPE_HINT.get(shape, f"{n} values")
        raise ValueError(f"{name} needs {want}, got {a.size}")
    a = a.reshape(shape)
    if not np.isfinite(a).all():
        raise ValueError(f"{name} has a non-finite value (NaN or inf): {a.tolist()}; give numbers")
    a.setflags(write=False)
    return a


def _contact_flags(contacts: Any) -> tuple[bool | None, ...] | None:
    c = tuple(contacts)
    if len(c) != 4:
        raise ValueError(f"contacts needs 4 entries (FL, FR, RL, RR), got {len(c)}")
    for v in c:
        if v is not None and not isinstance(v, bool | np.bool_):
            raise ValueError(
                f"contacts entries must be True, False or None (derived from height), got {v!r}"
            )
    flags = tuple(None if v is None else bool(v) for v in c)
    return None if all(v is None for v in flags) else flags


@dataclass(frozen=True, eq=False)
class Keyframe:
    """One keyframe (immutable; edits make new keyframes with :meth:`replace`)."""

    phase: float
    """Where it sits in the motion, in [0, 1] (cyclic motions: [0, 1))."""
    base_pos: np.ndarray
    """(3,) base origin, world frame, m."""
    base_rpy: np.ndarray
    """(3,) roll, pitch, yaw, rad (positive pitch = nose down)."""
    feet: np.ndarray
    """(4, 3) end-effector targets FL, FR, RL, RR in the base frame, m."""
    joint_pos: np.ndarray | None = None
    """(12,) direct leg joint angles, or None (the feet are solved by IK)."""
    contacts: tuple[bool | None, ...] | None = None
    """Per-leg contact override (None entries: derived from height), or None. It holds on the
    frames nearer this keyframe than any other (half-way to its neighbours)."""
    wheel_vel: np.ndarray | None = None
    """(4,) wheel speeds at this phase, rad/s, or None (Go2-W: derived as rolling). Between
    keyframes the difference from rolling is interpolated (None counts as no difference)."""

    def __post_init__(self) -> None:
        """Validate and freeze the fields.

        Raises:
            ValueError: a field with the wrong number of values, a NaN or infinite value, or a
                contact flag that is not True / False / None (the message names the field).
        """
        phase = float(finite_array(self.phase, (1,), "keyframe phase")[0])
        object.__setattr__(self, "phase", phase)
        for name, shape in (("base_pos", (3,)), ("base_rpy", (3,)), ("feet", (4, 3))):
            object.__setattr__(self, name, finite_array(getattr(self, name), shape, name))
        for name, shape in (("joint_pos", (12,)), ("wheel_vel", (4,))):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, finite_array(getattr(self, name), shape, name))
        if self.contacts is not None:
            object.__setattr__(self, "contacts", _contact_flags(self.contacts))

    def replace(self, **changes: Any) -> Keyframe:
        """A copy with some fields changed."""
        return replace(self, **changes)

    def mirrored(self, plane: str) -> Keyframe:
        """The keyframe reflected in the base's ``"left-right"`` or ``"front-rear"`` plane.

        Legs swap (FL<->FR, RL<->RR, or FL<->RL, FR<->RR); the reflected coordinate of every
        foot target changes sign; roll and yaw (left-right) or pitch and yaw (front-rear)
        change sign. Left-right also negates the hip abduction angles of direct joint angles
        and keeps the wheel speeds; front-rear negates the wheel speeds (rolling forward
        becomes rolling backward) and drops direct joint angles, keeping their feet (a rear
        leg's knee bends the same way as a front one's, so its angles do not mirror). The
        base position is kept. Mirroring twice in the same plane gives the keyframe back, except
        that front-rear mirroring leaves direct joint angles as their feet targets.
        """
        if plane not in _SWAP:
            raise ValueError(f"unknown mirror plane {plane!r}; choose one of {MIRROR_PLANES}")
        swap = _SWAP[plane]
        axis = 1 if plane == "left-right" else 0
        feet = self.feet[swap].copy()
        feet[:, axis] *= -1.0
        rpy = self.base_rpy.copy()
        if plane == "left-right":
            rpy[[0, 2]] *= -1.0
        else:
            rpy[[1, 2]] *= -1.0
        joints = None
        if self.joint_pos is not None and plane == "left-right":
            joints = self.joint_pos.reshape(4, 3)[swap].copy()
            joints[:, 0] *= -1.0
            joints = joints.reshape(12)
        wheels = None
        if self.wheel_vel is not None:
            wheels = self.wheel_vel[swap] * (1.0 if plane == "left-right" else -1.0)
        contacts = None if self.contacts is None else tuple(self.contacts[i] for i in swap)
        return self.replace(
            base_rpy=rpy, feet=feet, joint_pos=joints, wheel_vel=wheels, contacts=contacts
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON form (stored in a saved reference's ``meta["keyframes"]``)."""
        return {
            "phase": self.phase,
            "base_pos": self.base_pos.tolist(),
            "base_rpy": self.base_rpy.tolist(),
            "feet": self.feet.tolist(),
            "joint_pos": None if self.joint_pos is None else self.joint_pos.tolist(),
            "contacts": None if self.contacts is None else list(self.contacts),
            "wheel_vel": None if self.wheel_vel is None else self.wheel_vel.tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Keyframe:
        """Inverse of :meth:`to_dict`."""
        return cls(
            phase=d["phase"],
            base_pos=d["base_pos"],
            base_rpy=d["base_rpy"],
            feet=d["feet"],
            joint_pos=d.get("joint_pos"),
            contacts=d.get("contacts"),
            wheel_vel=d.get("wheel_vel"),
        )

    def same_as(self, other: Keyframe, tol: float = 1e-12) -> bool:
        """True when every field matches within ``tol``."""

        def close(a: np.ndarray | None, b: np.ndarray | None) -> bool:
            if a is None or b is None:
                return a is None and b is None
            return bool(np.allclose(a, b, atol=tol, rtol=0.0))

        return (
            abs(self.phase - other.phase) <= tol
            and close(self.base_pos, other.base_pos)
            and close(self.base_rpy, other.base_rpy)
            and close(self.feet, other.feet)
            and close(self.joint_pos, other.joint_pos)
            and close(self.wheel_vel, other.wheel_vel)
            and self.contacts == other.contacts
        )
