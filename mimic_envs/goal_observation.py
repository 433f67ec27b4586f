"""The student's ``goal/*`` observation block, built on the robot from an export's files.

A deployed student needs, every control step, the goal block the env gave it in training: the
reference one control step ahead. ``mimic export`` writes the reference it was trained on
beside the model (``<model stem>.reference.npz``) and describes the block in ``policy.json``
(``goal``: the reference file, the control-rate resampling, which row, the end of the motion,
and the forward-kinematics constants of the one channel that needs the measured state). A
fragment (it needs an export's ``policy.json`` and the robot's measured joint angles):

>>> goal = GoalObservation.from_description("policy.json")  # doctest: +SKIP
>>> block = goal(t, joint_pos)  # (goal size,) float64; t: steps since start  # doctest: +SKIP

How the env makes the block (:class:`~mimic_envs.envs.reference_track.ReferenceTrack`):

* the reference is sampled once at ``n + 1`` phases ``i / n``, ``n = round(duration_s /
  control_dt)``; its velocities are multiplied by ``time_scale = duration_s / (n control_dt)``
  (the motion is played that much faster or slower, so it lasts a whole number of steps);
* at control step ``t`` of an episode that started at row ``s`` (0 for phase 0, as
  ``mimic eval`` and a robot start), the current row is ``i_t = (s + t) mod n`` on a cyclic
  reference and ``min(s + t, n)`` on a non-cyclic one; the goal is row ``i_t + 1`` (one control
  step ahead, :data:`~mimic_envs.envs.observations.GOAL_STEP`), again wrapped modulo ``n``
  (cyclic) or clamped to ``n``, the last frame (non-cyclic: the episode ends there);
* every goal channel is a function of that row alone except ``goal/ee_error_body``: the
  reference end effectors minus the robot's own, both in their own base frame, so it takes the
  measured leg joint angles (the robot's end effectors come from them by the leg's forward
  kinematics, :func:`~mimic_envs.robots.kinematics.leg_fk`, with the constants of
  ``policy.json``'s ``kinematics``).

numpy only: no torch, no onnxruntime, no env.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mimic_envs.envs.observations import GOAL_STEP, STUDENT
from mimic_envs.envs.reference_track import ReferenceTrack
from mimic_envs.references import Reference
from mimic_envs.references.npz_file import read_npz
from mimic_envs.robots.kinematics import leg_fk

GOAL_CHANNELS: tuple[str, ...] = tuple(n for n in STUDENT if n.startswith("goal/"))
"""The student's goal channels, in observation order (one contiguous block)."""
MEASURED = {"goal/ee_error_body": "joint_pos"}
"""Goal channels that depend on the robot's measured state, and what they take."""
TRACK_COLUMNS = {
    "goal/ref_projected_gravity": "gravity",
    "goal/ref_lin_vel": "lin_vel_body",
    "goal/ref_ang_vel": "ang_vel_body",
    "goal/ref_joint_pos": "joint_pos",
    "goal/ref_joint_vel": "joint_vel",
    "goal/phase": "phase",
}
"""Goal channel -> its column of :meth:`ReferenceTrack.invariant_table` (the row alone)."""
KINEMATICS_KEYS = ("thigh_length", "calf_length", "foot_offset_x", "thigh_offsets_y",
                   "hip_offsets", "num_wheels")  # fmt: skip


@dataclass(frozen=True)
class LegKinematics:
    """The constants of the legs' forward kinematics (and the wheel count): what
    :class:`ReferenceTrack` and :func:`leg_fk` read of a robot spec."""

    thigh_length: float
    calf_length: float
    foot_offset_x: float
    thigh_offsets_y: np.ndarray
    """(4,) sideways offset of each thigh from its hip, m."""
    hip_offsets: np.ndarray
    """(4, 3) hip joint positions in the base frame, m."""
    num_wheels: int

    @classmethod
    def of(cls, spec: Any) -> LegKinematics:
        """The constants of a :class:`~mimic_envs.robots.RobotSpec`."""
        return cls(**{k: getattr(spec, k) for k in KINEMATICS_KEYS})

    @classmethod
    def from_record(cls, record: dict[str, Any]) -> LegKinematics:
        """The constants from ``policy.json``'s ``kinematics``."""
        return cls(
            thigh_length=float(record["thigh_length"]),
            calf_length=float(record["calf_length"]),
            foot_offset_x=float(record["foot_offset_x"]),
            thigh_offsets_y=np.asarray(record["thigh_offsets_y"], dtype=float),
            hip_offsets=np.asarray(record["hip_offsets"], dtype=float),
            num_wheels=int(record["num_wheels"]),
        )

    def record(self) -> dict[str, Any]:
        """The constants as JSON values (``policy.json``'s ``kinematics``)."""
        out: dict[str, Any] = {k: np.asarray(getattr(self, k)).tolist() for k in KINEMATICS_KEYS}
        out["unit"] = "m"
        out["fk"] = "mimic_envs.robots.kinematics.leg_fk: end effectors in the base frame"
        return out


class GoalObservation:
    """The student's goal block at control step ``t``, from the reference and the constants.

    Args:
        reference: the reference the student was trained on (a :class:`Reference` or the
            ``.npz`` that ``mimic export`` wrote).
        kinematics: the robot's leg kinematics.
        control_dt: seconds per control step (``policy.json``: ``goal.control_dt_s``).

    Attributes:
        track: the reference at control rate (:class:`ReferenceTrack`).
        num_steps, cyclic, time_scale: its ``n``, whether it wraps, its velocity factor.
    """

    def __init__(
        self, reference: Reference | str | Path, kinematics: LegKinematics, control_dt: float
    ) -> None:
        ref = reference if isinstance(reference, Reference) else read_npz(reference)
        self.reference = ref
        self.kinematics = kinematics
        self.track = ReferenceTrack(ref, kinematics, control_dt, (GOAL_STEP,), GOAL_STEP)  # type: ignore[arg-type]
        self.num_steps = self.track.num_steps
        self.cyclic = self.track.cyclic
        self.time_scale = self.track.time_scale
        self._table, self._cols = self.track.invariant_table()

    @classmethod
    def from_description(
        cls,
        description: str | Path,
        reference: str | Path | None = None,
        *,
        check_fingerprint: bool = True,
    ) -> GoalObservation:
        """The goal block of an export: its ``policy.json`` (the reference file it names,
        relative to the description's folder, is read unless ``reference`` is given).

        Args:
            check_fingerprint: refuse a reference whose fingerprint is not the one the
                description records (``goal.reference_fingerprint``); False takes any
                reference of the recorded length.

        Raises:
            ValueError: the description has no ``goal`` record (a teacher, or an export
                written before it), the reference is not the recorded one (its fingerprint),
                or its length does not give the recorded ``num_steps``.
        """
        path = Path(description)
        d = json.loads(path.read_text())
        goal = d.get("goal")
        if not isinstance(goal, dict):
            raise ValueError(
                f"{path} has no 'goal' record (a teacher's description, or one exported before "
                "it); export the student again (mimic export RUN_DIR)"
            )
        ref_path = Path(reference) if reference else path.parent / goal["reference_file"]
        ref = read_npz(ref_path)
        recorded = goal.get("reference_fingerprint")
        if check_fingerprint and recorded not in (None, ref.fingerprint):
            raise ValueError(
                f"{ref_path} is reference {ref.fingerprint}, {path} records {recorded}: pass "
                "the reference file written with this export (or check_fingerprint=False)"
            )
        out = cls(ref, LegKinematics.from_record(d["kinematics"]), goal["control_dt_s"])
        if out.num_steps != goal["num_steps"]:
            raise ValueError(
                f"{ref_path} gives {out.num_steps} control steps per pass, {path} records "
                f"{goal['num_steps']}: pass the reference file written with this export"
            )
        return out

    @property
    def size(self) -> int:
        """Entries of the goal block."""
        return int(self(0, np.zeros(12)).shape[0])

    def row(self, t: int, start_row: int = 0) -> int:
        """The reference row (0 .. n) the goal block describes at control step ``t`` of an
        episode that started at row ``start_row``."""
        n = self.num_steps
        if self.cyclic:
            return ((start_row + t) % n + GOAL_STEP) % n
        return min(min(start_row + t, n) + GOAL_STEP, n)

    def __call__(self, t: int, joint_pos: Any, start_row: int = 0) -> np.ndarray:
        """The goal block (float64) at control step ``t`` (0: the episode's first
        observation), given the measured leg joint angles ``joint_pos`` (12,) in joint order
        (the first 12 of ``joint_order``: no wheels); cast it to float32 with the rest of the
        observation.

        Raises:
            ValueError: ``joint_pos`` is not 12 angles.
        """
        legs = np.asarray(joint_pos, dtype=float)
        if legs.shape != (12,):
            raise ValueError(
                f"joint_pos must be the 12 measured leg joint angles (the first 12 of "
                f"policy.json's joint_order, rad), got shape {legs.shape}"
            )
        r = self._table[self.row(t, start_row)]
        ref_ee = r[self._cols["ee_body"]].reshape(-1, 3)
        measured = leg_fk(self.kinematics, legs)  # type: ignore[arg-type]
        parts = {name: r[self._cols[col]] for name, col in TRACK_COLUMNS.items()}
        parts["goal/ee_error_body"] = (ref_ee - measured).reshape(-1)
        return np.concatenate([parts[name] for name in GOAL_CHANNELS])


def goal_record(core: Any, reference_file: str, fingerprint: str, start: int) -> dict[str, Any]:
    """``policy.json``'s ``goal``: how the student's goal block is made (``core``: the env's
    :class:`~mimic_envs.envs.core.MimicCore`; ``start``: the block's first index)."""
    tr = core.track
    sizes = {n: core.layouts.student[n].stop - core.layouts.student[n].start for n in GOAL_CHANNELS}
    return {
        "channels": list(GOAL_CHANNELS),
        "start": start,
        "stop": start + sum(sizes.values()),
        "reference_file": reference_file,
        "reference_fingerprint": fingerprint,
        "control_dt_s": float(core.dt),
        "num_steps": int(tr.num_steps),
        "cyclic": bool(tr.cyclic),
        "time_scale": float(tr.time_scale),
        "sampling": "the reference sampled once at n + 1 phases i / n (n = num_steps = "
        "round(duration_s / control_dt_s)); velocities multiplied by time_scale = duration_s / "
        "(n control_dt_s)",
        "row": "one control step ahead: at control step t (0 = the episode's first observation) "
        "of an episode started at row s (0 for phase 0), the current row is i_t = (s + t) mod n "
        "(cyclic) or min(s + t, n) (non-cyclic), and the goal is row i_t + 1, wrapped modulo n "
        "(cyclic) or clamped to n, the last frame (non-cyclic; the episode ends at i_t = n)",
        "measured": "goal/ee_error_body is the only channel that depends on the robot: "
        "reference end effectors minus leg_fk(measured leg joint_pos), both in their own base "
        "frame (constants in kinematics); every other goal channel is the row alone",
        "compute": "mimic_envs.goal_observation.GoalObservation.from_description(THIS_FILE)"
        "(t, joint_pos)",
    }


def goal_entries(env: Any, obs_mode: str, reference_file: str, reference: Any) -> dict[str, Any]:
    """``goal`` and ``kinematics`` of a student's export description (none for other modes):
    ``env`` is the policy's env, ``reference`` the reference written beside the model."""
    if obs_mode != "student":
        return {}
    u = env.unwrapped
    start = u.obs_layout[GOAL_CHANNELS[0]].start
    record = goal_record(u.core, reference_file, reference.fingerprint, start)
    if reference is not u.reference:  # the recorded file, not the env's: its own length
        track = ReferenceTrack(reference, u.robot_spec, u.core.dt)
        record.update(num_steps=track.num_steps, cyclic=bool(track.cyclic),
                      time_scale=float(track.time_scale))  # fmt: skip
    return {"goal": record, "kinematics": LegKinematics.of(u.robot_spec).record()}
