"""The `Reference` type: a kinematic reference trajectory, its file format and interpolation.

File layout (``.npz``, no pickles), T+1 keyframes at phases ``phi_t = t / T``:

========== =========== ====================================================================
key        shape       meaning
========== =========== ====================================================================
base_pos   (T+1, 3)    base position, world frame, m
base_quat  (T+1, 4)    base orientation, unit quaternion (w, x, y, z), world frame
joint_pos  (T+1, 12)   leg joint angles, rad, in the robot spec's joint order
wheel_vel  (T+1, 4)    wheel velocities, rad/s (Go2-W; ``(T+1, 0)`` or absent for Go2)
foot_pos   (T+1, 4, 3) end-effector points FL, FR, RL, RR, world frame, m, from FK
contacts   (T+1, 4)    bool, end effector in contact: low and planted (below)
meta       ()          JSON string: robot, skill, duration_s, cyclic, aerial, prompt,
                       generator, program, unit_tests, tokens, created, ...
========== =========== ====================================================================

Velocities are derived on load by finite differences over ``dt = duration_s / T``.

Contact flags: an end effector is in contact in a frame when its lowest point (foot sphere or
wheel disc) is within 1.5 cm of the ground **and** it is planted: its contact point slides at
most 0.1 m/s horizontally (a Go2-W wheel: along its rolling direction, so a wheel rolling
without slipping is planted and skid-steer scrub sideways does not unplant it). A foot that
skims the ground is not in contact. References made by ``reference_gen`` follow this rule
(``reference_gen.validation.unit_tests.contact_flags`` recomputes it; the thresholds are
``UnitTestSettings.contact_tolerance`` and ``planted_speed``).
"""

from __future__ import annotations

import copy
import hashlib
import math
import pickle
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mimic_envs.ground import rotations
from mimic_envs.references.frame_rates import frame_rates
from mimic_envs.references.meta_json import JSON_FIX, UnstorableMetaError, meta_json
from mimic_envs.references.skill_names import CAMEL_CASE, skill_name_error
from mimic_envs.robots import normalize_name

ARRAY_KEYS: tuple[str, ...] = (
    "base_pos",
    "base_quat",
    "joint_pos",
    "wheel_vel",
    "foot_pos",
    "contacts",
)
REQUIRED_META: tuple[str, ...] = ("robot", "skill", "duration_s", "cyclic", "aerial")
MIN_DURATION_S = 0.1
"""Shortest reference, seconds (5 control steps at 50 Hz): velocities are finite differences
over ``duration_s / T``, and a motion of a few microseconds would make them overflow."""
NUM_LEG_JOINTS = 12
NUM_WHEELS = {"go2": 0, "go2w": 4}
QUAT_NORM_TOL = 1e-3


class InvalidReferenceError(ValueError):
    """A reference file or array is malformed. The message names the file and the field."""

    def __init__(self, source: str, field_name: str, problem: str, fix: str = "") -> None:
        self.source = source
        self.field = field_name
        self.problem = problem
        self.fix = fix
        msg = f"invalid reference {source}: field '{field_name}' {problem}"
        if fix:
            msg += f"; {fix}"
        super().__init__(msg)


class ReferenceMeta(dict):
    """A reference's ``meta``: a dict that refuses edits in place (a validated reference's
    duration, robot or skill cannot change under it); :meth:`Reference.with_meta` makes a
    copy with keys changed. ``dict(meta)`` or ``meta.copy()`` is a plain, editable dict."""

    def _refuse(self, *args: Any, **kwargs: Any) -> None:
        raise TypeError(
            "Reference.meta is read-only; use ref.with_meta(key=value) for a copy with a key "
            "changed"
        )

    __setitem__ = __delitem__ = __ior__ = _refuse
    update = setdefault = pop = popitem = clear = _refuse  # type: ignore[assignment]

    def __reduce__(self) -> tuple[type, tuple[dict[str, Any]]]:
        return type(self), (dict(self),)  # pickle and deepcopy rebuild it whole


@dataclass(frozen=True)
class ReferenceFrame:
    """The reference state at one phase (or a batch of phases: arrays gain a leading axis)."""

    phase: np.ndarray
    base_pos: np.ndarray
    base_quat: np.ndarray
    base_lin_vel: np.ndarray
    """World frame, m/s."""
    base_ang_vel: np.ndarray
    """World frame, rad/s."""
    joint_pos: np.ndarray
    joint_vel: np.ndarray
    wheel_vel: np.ndarray
    foot_pos: np.ndarray
    contacts: np.ndarray


@dataclass(frozen=True, eq=False)
class Reference:
    """A reference trajectory of T+1 keyframes, validated on construction.

    Construct it from arrays (``Reference(base_pos=..., ..., meta={...})``) or load it with
    :func:`mimic_envs.references.load_file`. Every array is read-only, and so is ``meta``
    (a :class:`ReferenceMeta`, a deep copy of the dict given): :meth:`with_meta` makes a copy
    with keys changed.

    Raises:
        InvalidReferenceError: a field has the wrong shape, a non-finite value, a non-unit
            quaternion, the wrong number of joints for its robot, or ``meta`` misses a key.
    """

    base_pos: np.ndarray
    base_quat: np.ndarray
    joint_pos: np.ndarray
    foot_pos: np.ndarray
    contacts: np.ndarray
    meta: ReferenceMeta
    wheel_vel: np.ndarray | None = None
    source: str = field(default="<in memory>", compare=False)
    """Where the reference came from (a file path), used in error messages."""

    def __post_init__(self) -> None:
        src = self.source
        meta = _validate_meta(self.meta, src)
        robot = meta["robot"]
        n_frames = _as_array(self.base_pos, src, "base_pos").shape[0]
        if n_frames < 2:
            raise InvalidReferenceError(src, "base_pos", f"has {n_frames} frame(s), need >= 2")
        n_wheels = NUM_WHEELS[robot]
        wheel = self.wheel_vel
        if n_wheels == 0 and (wheel is None or np.size(wheel) == 0):
            wheel = np.zeros((n_frames, 0))
        elif wheel is None:
            raise InvalidReferenceError(
                src,
                "wheel_vel",
                f"is missing; robot '{robot}' has {n_wheels} wheels",
                f"store wheel velocities of shape ({n_frames}, {n_wheels}) "
                "(zeros for locked wheels)",
            )
        expected = {
            "base_pos": (n_frames, 3),
            "base_quat": (n_frames, 4),
            "joint_pos": (n_frames, NUM_LEG_JOINTS),
            "wheel_vel": (n_frames, n_wheels),
            "foot_pos": (n_frames, 4, 3),
            "contacts": (n_frames, 4),
        }
        values = {
            "base_pos": self.base_pos,
            "base_quat": self.base_quat,
            "joint_pos": self.joint_pos,
            "wheel_vel": wheel,
            "foot_pos": self.foot_pos,
            "contacts": self.contacts,
        }
        for key, shape in expected.items():
            arr = _as_array(values[key], src, key, boolean=key == "contacts")
            if arr.shape != shape:
                hint = ""
                if key in ("joint_pos", "wheel_vel") and arr.ndim == 2:
                    hint = (
                        f"robot '{robot}' has {shape[1]} "
                        f"{'leg joints' if key == 'joint_pos' else 'wheels'}; regenerate it "
                        f"with --robot {robot} or set meta['robot'] to the robot it was made for"
                    )
                raise InvalidReferenceError(
                    src, key, f"has shape {arr.shape}, expected {shape}", hint
                )
            if key != "contacts" and not np.all(np.isfinite(arr)):
                bad = np.argwhere(~np.isfinite(arr.reshape(n_frames, -1)))[0, 0]
                raise InvalidReferenceError(
                    src, key, f"has a non-finite value (NaN or inf), first at frame {bad}"
                )
            arr.setflags(write=False)
            object.__setattr__(self, key, arr)
        norms = np.linalg.norm(self.base_quat, axis=1)
        off = np.abs(norms - 1.0) > QUAT_NORM_TOL
        if off.any():
            i = int(np.argmax(off))
            raise InvalidReferenceError(
                src,
                "base_quat",
                f"is not a unit quaternion at frame {i} (norm {norms[i]:.6f})",
                "normalize the quaternions (w, x, y, z) before saving",
            )
        object.__setattr__(self, "meta", meta)
        object.__setattr__(self, "_derived", _derive_velocities(self))

    # ----------------------------------------------------------------------------- metadata
    @property
    def robot(self) -> str:
        """Registry robot name, ``"go2"`` or ``"go2w"``."""
        return self.meta["robot"]

    @property
    def skill(self) -> str:
        """Skill name in CamelCase (the env id's ``<Skill>``)."""
        return self.meta["skill"]

    @property
    def duration_s(self) -> float:
        """Duration of one pass through phase 0 -> 1, s."""
        return float(self.meta["duration_s"])

    @property
    def cyclic(self) -> bool:
        """True when the motion repeats (phase wraps, the root offset carries forward)."""
        return bool(self.meta["cyclic"])

    @property
    def aerial(self) -> bool:
        """True when the skill has flight phases (the air-time unit test is skipped)."""
        return bool(self.meta["aerial"])

    @property
    def num_frames(self) -> int:
        """Number of keyframes, T+1."""
        return int(self.base_pos.shape[0])

    @property
    def dt(self) -> float:
        """Time between keyframes, s."""
        return self.duration_s / (self.num_frames - 1)

    # ---------------------------------------------------------------------- derived arrays
    @property
    def base_lin_vel(self) -> np.ndarray:
        """(T+1, 3) base linear velocity, world frame, m/s."""
        return self._derived["base_lin_vel"]

    @property
    def base_ang_vel(self) -> np.ndarray:
        """(T+1, 3) base angular velocity, world frame, rad/s."""
        return self._derived["base_ang_vel"]

    @property
    def joint_vel(self) -> np.ndarray:
        """(T+1, 12) leg joint velocities, rad/s."""
        return self._derived["joint_vel"]

    @property
    def foot_vel(self) -> np.ndarray:
        """(T+1, 4, 3) end-effector velocities, world frame, m/s."""
        return self._derived["foot_vel"]

    @property
    def cycle_offset(self) -> tuple[np.ndarray, float]:
        """Root displacement over one cycle: (world xy-z translation (3,), yaw change rad).

        A cyclic reference repeats with its root shifted by this much each cycle. The yaw
        change is that of the base x axis's heading; where that axis is vertical at either end
        (pitch +-90 deg, a handstand), which leaves its heading undefined, it is the turn about
        world z that best carries the first orientation onto the last (the same angle whenever
        the two differ by a turn about z, as a closed cycle's do).
        """
        q0, q1 = self.base_quat[0], self.base_quat[-1]
        # cos(pitch): the length of the base x axis's horizontal part, whose heading is yaw
        level = np.cos(rotations.quat_to_euler(self.base_quat[[0, -1]])[:, 1])
        if level.min() > 1e-6:
            delta_yaw = float(rotations.quat_yaw(q1) - rotations.quat_yaw(q0))
        else:
            turn = rotations.quat_mul(q1, rotations.quat_conj(q0))  # world frame: q1 = turn q0
            delta_yaw = 2.0 * math.atan2(turn[3], turn[0])  # its twist about world z
        delta_yaw = (delta_yaw + math.pi) % (2 * math.pi) - math.pi
        return self.base_pos[-1] - self.base_pos[0], delta_yaw

    def cycle_transform(self, cycles: int) -> tuple[float, np.ndarray]:
        """Root transform after ``cycles`` repetitions of a cyclic reference.

        A world point ``x`` of the first cycle sits at ``Rz(yaw) @ x + translation`` in cycle
        ``cycles``: each cycle turns the motion by the cycle's yaw change about the start
        position and shifts it by the cycle's horizontal displacement (the height does not
        accumulate); negative ``cycles`` are the cycles before the first. Non-cyclic
        references return the identity.
        """
        yaw, translation = self.cycle_transforms(np.array([int(cycles)]))
        return float(yaw[0]), translation[0]

    def cycle_transforms(self, cycles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`cycle_transform` of many cycle numbers at once: yaw (C,), translation (C, 3).

        In closed form (the same cost for any cycle): one cycle is ``x -> Rz(d) x + t1``, so
        ``c`` cycles translate by ``(sum_k Rz(k d)) t1``, in the complex plane
        ``t1 e^(i (c-1) d / 2) sin(c d / 2) / sin(d / 2)`` (``c t1`` when ``d = 0``), which
        holds for negative ``c`` too.
        """
        c = np.asarray(cycles, dtype=float).reshape(-1)
        if not self.cyclic:
            return np.zeros_like(c), np.zeros((len(c), 3))
        offset, dyaw = self.cycle_offset
        p0 = np.array([self.base_pos[0, 0], self.base_pos[0, 1], 0.0])
        step = np.array([offset[0], offset[1], 0.0])
        t1 = p0 + step - rotations.rot_z(dyaw) @ p0
        if dyaw == 0.0:
            gain = c.astype(complex)
        else:
            gain = np.sin(0.5 * c * dyaw) / math.sin(0.5 * dyaw) * np.exp(0.5j * (c - 1) * dyaw)
        moved = gain * complex(t1[0], t1[1])
        translation = np.stack([moved.real, moved.imag, np.zeros_like(c)], axis=1)
        return c * dyaw, translation

    # ---------------------------------------------------------------------- interpolation
    def wrap_phase(self, phi: np.ndarray | float) -> np.ndarray:
        """Map a phase to [0, 1]: wrapped for cyclic references, clipped otherwise."""
        phi = np.asarray(phi, dtype=float)
        if self.cyclic:
            return np.where((phi >= 0.0) & (phi <= 1.0), phi, np.mod(phi, 1.0))
        return np.clip(phi, 0.0, 1.0)

    def sample(self, phi: np.ndarray | float) -> ReferenceFrame:
        """Interpolate the reference at phase ``phi`` (scalar or array).

        Vectors interpolate linearly, the quaternion by slerp, contacts take the nearest
        keyframe. Cyclic references wrap ``phi`` into [0, 1] (without adding the root offset
        of earlier cycles; see :attr:`cycle_offset`); others clip it. At a keyframe phase
        ``t / T`` the keyframe itself is returned.

        Raises:
            ValueError: a phase is NaN or infinite.
        """
        finite = np.isfinite(phi)
        if not finite.all():
            bad = np.asarray(phi, dtype=float)[~finite].ravel()[0]
            raise ValueError(f"Reference.sample: phase must be a finite number, got {bad}")
        p = self.wrap_phase(phi)
        last = self.num_frames - 1
        x = p * last
        i = np.minimum(np.floor(x).astype(int), last - 1)
        f = x - i
        j = i + 1
        near = np.where(f < 0.5, i, j)

        def lerp(a: np.ndarray) -> np.ndarray:
            ff = f.reshape(f.shape + (1,) * (a.ndim - 1))
            return a[i] * (1.0 - ff) + a[j] * ff

        d = self._derived
        return ReferenceFrame(
            phase=p,
            base_pos=lerp(self.base_pos),
            base_quat=rotations.slerp(self.base_quat[i], self.base_quat[j], f),
            base_lin_vel=lerp(d["base_lin_vel"]),
            base_ang_vel=lerp(d["base_ang_vel"]),
            joint_pos=lerp(self.joint_pos),
            joint_vel=lerp(d["joint_vel"]),
            wheel_vel=lerp(self.wheel_vel),
            foot_pos=lerp(self.foot_pos),
            contacts=self.contacts[near],
        )

    # ----------------------------------------------------------------------------- file IO
    def to_npz_dict(self) -> dict[str, np.ndarray]:
        """The arrays and JSON meta exactly as written to an ``.npz`` file.

        Raises:
            TypeError: a ``meta`` value (changed inside a nested value after construction)
                cannot be stored as JSON; the message names its key.
        """
        out = {k: np.asarray(getattr(self, k)) for k in ARRAY_KEYS}
        try:
            text = meta_json(self.meta)
        except UnstorableMetaError as exc:
            raise TypeError(
                f"cannot save reference {self.source}: {exc.where} {exc.why}; {JSON_FIX}"
            ) from None
        out["meta"] = np.array(text)
        return out

    @property
    def fingerprint(self) -> str:
        """16 hex digits of a SHA-256 over the arrays and ``meta``: the same ones give the same
        fingerprint wherever they are stored (a run records the one it trained on)."""
        digest = hashlib.sha256()
        for key in ARRAY_KEYS:
            value = getattr(self, key)
            if value is not None:
                a = np.ascontiguousarray(value)
                digest.update(f"{key}:{a.dtype.str}:{a.shape}".encode())
                digest.update(a.tobytes())
        digest.update(meta_json(self.meta).encode())
        return digest.hexdigest()[:16]

    def copy(self) -> Reference:
        """A copy whose arrays and ``meta`` (deep-copied) are its own: changing the copy leaves
        this reference alone. Nothing is validated or derived again, so it is cheap."""
        new = copy.copy(self)  # the same fields, validated and derived once already
        for key in ARRAY_KEYS:
            object.__setattr__(new, key, _readonly_copy(getattr(self, key)))
        object.__setattr__(new, "meta", ReferenceMeta(_copy_meta(dict(self.meta))))
        derived = {k: _readonly_copy(v) for k, v in self._derived.items()}
        object.__setattr__(new, "_derived", derived)
        return new

    def with_meta(self, **updates: Any) -> Reference:
        """A copy with ``meta`` keys updated (e.g. a new ``skill`` name).

        Raises:
            InvalidReferenceError: an update is invalid; the message says it came from here
                (not from the file the reference was read from).
        """
        meta = dict(self.meta)
        meta.update(updates)
        try:
            return Reference(
                base_pos=self.base_pos,
                base_quat=self.base_quat,
                joint_pos=self.joint_pos,
                wheel_vel=self.wheel_vel,
                foot_pos=self.foot_pos,
                contacts=self.contacts,
                meta=meta,
                source=self.source,
            )
        except InvalidReferenceError as exc:
            if not exc.field.startswith("meta"):
                raise
            raise InvalidReferenceError(
                f"{self.source} + with_meta({', '.join(updates)})",
                exc.field,
                exc.problem,
                exc.fix,
            ) from None

    def __repr__(self) -> str:
        return (
            f"Reference(robot={self.robot!r}, skill={self.skill!r}, frames={self.num_frames}, "
            f"duration_s={self.duration_s:g}, cyclic={self.cyclic}, aerial={self.aerial}, "
            f"source={self.source!r})"
        )


def _as_array(x: Any, src: str, key: str, boolean: bool = False) -> np.ndarray:
    try:
        arr = np.array(x, dtype=bool if boolean else float)
    except (TypeError, ValueError) as exc:
        raise InvalidReferenceError(src, key, f"is not a numeric array ({exc})") from None
    return arr


def _validate_meta(meta: Any, src: str) -> ReferenceMeta:
    if not isinstance(meta, Mapping):
        raise InvalidReferenceError(src, "meta", f"must be a dict, got {type(meta).__name__}")
    for key in REQUIRED_META:
        if key not in meta:
            raise InvalidReferenceError(src, f"meta.{key}", "is missing")
    out = dict(meta)
    try:
        out["robot"] = normalize_name(meta["robot"])
    except ValueError as exc:
        raise InvalidReferenceError(src, "meta.robot", str(exc)) from None
    skill = meta["skill"]
    if not isinstance(skill, str) or not CAMEL_CASE.match(skill):  # names of any age load
        raise InvalidReferenceError(src, "meta.skill", str(skill_name_error(skill)))
    try:
        duration = float(meta["duration_s"])
    except (TypeError, ValueError):
        duration = float("nan")
    if not math.isfinite(duration) or duration < MIN_DURATION_S:
        raise InvalidReferenceError(
            src,
            "meta.duration_s",
            f"must be a number of seconds of at least {MIN_DURATION_S:g}, got "
            f"{meta['duration_s']!r}",
        )
    out["duration_s"] = duration
    for key in ("cyclic", "aerial"):
        if not isinstance(meta[key], bool | np.bool_):
            raise InvalidReferenceError(
                src, f"meta.{key}", f"must be true or false, got {meta[key]!r}"
            )
        out[key] = bool(meta[key])
    try:
        meta_json(out)
    except UnstorableMetaError as exc:
        raise InvalidReferenceError(src, exc.where, exc.why, JSON_FIX) from None
    return ReferenceMeta(_copy_meta(out))  # the caller's nested values stay the caller's


def _copy_meta(meta: dict[str, Any]) -> dict[str, Any]:
    """A deep copy of ``meta``: a pickle round trip, 4x faster than ``copy.deepcopy`` here."""
    try:
        return pickle.loads(pickle.dumps(meta, protocol=pickle.HIGHEST_PROTOCOL))
    except Exception:  # a value set after construction that does not pickle
        return copy.deepcopy(meta)


def _readonly_copy(arr: np.ndarray) -> np.ndarray:
    out = arr.copy()
    out.setflags(write=False)
    return out


def _derive_velocities(ref: Reference) -> dict[str, np.ndarray]:
    dt = ref.dt
    cyc = ref.cyclic
    yaw = ref.cycle_offset[1] if cyc else 0.0
    q = ref.base_quat
    derived = {
        "base_lin_vel": frame_rates(np.diff(ref.base_pos, axis=0) / dt, cyc, yaw),
        "base_ang_vel": frame_rates(rotations.angular_velocity(q[:-1], q[1:], dt), cyc, yaw),
        "joint_vel": frame_rates(np.diff(ref.joint_pos, axis=0) / dt, cyc),
        "foot_vel": frame_rates(np.diff(ref.foot_pos, axis=0) / dt, cyc, yaw),
    }
    for arr in derived.values():
        arr.setflags(write=False)
    return derived
