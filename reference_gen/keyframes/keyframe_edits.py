"""The pose edits of one keyframe of a :class:`~reference_gen.keyframes.KeyframeSession`: its
base pose, a foot, its joint angles, contact flags, wheel speeds, a mirror image.

:class:`KeyframeEdits` is a part of the session class: each edit builds the changed keyframe
(:mod:`.pose_edits` solves the legs) and hands it to the session's ``_replace`` under its lock,
which checks it, records the undo step and tells the listeners.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from typing import TYPE_CHECKING

from reference_gen.keyframes.keyframe import MIRROR_PLANES, Keyframe
from reference_gen.keyframes.pose_edits import foot_target, with_foot, with_joints

if TYPE_CHECKING:
    from mimic_envs.robots import RobotSpec


class KeyframeEdits:
    """Edits of keyframe ``index`` (see :class:`~reference_gen.keyframes.KeyframeSession`)."""

    spec: RobotSpec
    _lock: threading.RLock

    def _get(self, index: int) -> Keyframe:
        raise NotImplementedError

    def _replace(self, index: int, kf: Keyframe, group: object = None) -> int:
        raise NotImplementedError

    def set_base_pose(
        self,
        index: int,
        pos: Sequence[float] | None = None,
        rpy: Sequence[float] | None = None,
        *,
        group: object = None,
    ) -> None:
        """Set keyframe ``index``'s base position (world, m) and / or roll, pitch, yaw (rad).
        The feet stay where they are in the base frame.

        ``group``: edits with the same (not None) group less than
        :data:`~.edit_history.GROUP_S` apart are one undo step (the editor passes one per
        drag); by default every call is its own step.

        Raises:
            ValueError: not 3 finite numbers, or angles that make the base turn, to or from a
                neighbouring keyframe, differently from how they count (half a turn or more
                that the interpolation takes the shorter way; see
                :mod:`reference_gen.keyframes.turns`). The message names the fixes.
        """
        with self._lock:
            k = self._get(index)
            self._replace(
                index,
                k.replace(
                    base_pos=k.base_pos if pos is None else pos,
                    base_rpy=k.base_rpy if rpy is None else rpy,
                ),
                group=group,
            )

    def set_foot(self, index: int, leg: str, pos: Sequence[float], *, group: object = None) -> None:
        """Put ``leg``'s end effector of keyframe ``index`` at ``pos`` (base frame, m).

        The leg is solved by IK at once; direct joint angles of the keyframe are replaced by
        the solution (the other legs keep their angles). ``group``: as in
        :meth:`set_base_pose`.

        Raises:
            UnreachableTargetError: the target is out of reach or needs a joint past its
                limit; the message names the leg and the distance. The keyframe is unchanged.
            ValueError: ``pos`` is not 3 finite numbers.
        """
        target = foot_target(leg, pos)
        with self._lock:
            k = self._get(index)
            self._replace(index, with_foot(self.spec, k, leg, target), group=group)

    def set_joints(self, index: int, joint_pos: Sequence[float] | None) -> None:
        """Give keyframe ``index`` direct leg joint angles (12,), or None to solve its feet by IK
        again. The feet follow from forward kinematics.

        Raises:
            UnreachableTargetError: an angle is outside its joint range.
        """
        with self._lock:
            k = self._get(index)
            if joint_pos is None:
                self._replace(index, k.replace(joint_pos=None))
                return
            self._replace(index, with_joints(self.spec, k, index, joint_pos))

    def set_contacts(self, index: int, contacts: Sequence[bool | None] | None) -> None:
        """Override keyframe ``index``'s contact flags FL, FR, RL, RR (True / False; None
        entries: derived from height). An override holds on the frames nearer this keyframe
        than any other, up to half-way to its neighbours (add keyframes to narrow it).

        Raises:
            ValueError: not 4 entries, or an entry that is not True, False or None.
        """
        with self._lock:
            self._replace(index, self._get(index).replace(contacts=contacts))

    def set_wheel_vel(self, index: int, wheel_vel: Sequence[float] | None) -> None:
        """Give keyframe ``index`` wheel speeds (4,) rad/s, or None for rolling (Go2-W)."""
        if not self.spec.has_wheels and wheel_vel is not None:
            raise ValueError(f"robot {self.spec.name} has no wheels")
        with self._lock:
            self._replace(index, self._get(index).replace(wheel_vel=wheel_vel))

    def mirror(self, index: int, plane: str = "left-right") -> None:
        """Reflect keyframe ``index`` in the ``"left-right"`` or ``"front-rear"`` plane (see
        :meth:`Keyframe.mirrored`, also for what mirroring twice gives back)."""
        if plane not in MIRROR_PLANES:
            raise ValueError(f"unknown mirror plane {plane!r}; choose one of {MIRROR_PLANES}")
        with self._lock:
            self._replace(index, self._get(index).mirrored(plane))
