"""`MimicEnvConfig`: every tunable of the imitation env, grouped, typed and documented.

Groups: ``sim`` (physics and timing), ``control`` (action mapping), ``reward`` (imitation
kernels and regularizers), ``termination``, ``randomization`` (domain randomization and
pushes), ``noise`` (observation noise), ``observation``, ``reference`` (how the reference is
played) and ``render``.

Change a value without editing code, in any of these forms::

    MimicEnv(..., reward__joint_pos_weight=0.6)                # group__field keyword
    MimicEnv(..., reward={"joint_pos_weight": 0.6})            # a group as a dict
    MimicEnv(..., config={"reward": {"joint_pos_weight": 0.6}})  # nested dict
    MimicEnv(..., config=MimicEnvConfig(reward=RewardConfig(joint_pos_weight=0.6)))

An unknown group or field raises :class:`UnknownConfigKeyError` (a ``ValueError``, and a
``TypeError`` like any unexpected keyword argument, which is what wrappers such as torchrl's
``GymEnv`` probe for): one line naming the key passed and the closest valid names (the env's
keywords and ``group__field`` keys; :func:`valid_keys` lists them all); a value of the wrong
type raises ``TypeError``.
"""

from __future__ import annotations

import dataclasses
import difflib
import types
import typing
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from mimic_envs.envs.config_validation import validate

Range = tuple[float, float]


class UnknownConfigKeyError(ValueError, TypeError):
    """An override names no config group or field; the message lists the valid ones."""


class ConfigValueTypeError(TypeError, ValueError):
    """A config value has the wrong type (a ``TypeError``, and a ``ValueError`` so that callers
    reporting bad user input, like the ``mimic`` command, handle it with the other errors)."""


@dataclass(frozen=True)
class SimConfig:
    """Physics and timing (MimicKit's "engine" config)."""

    frame_skip: int = 5
    """Physics steps per control step: 5 x the models' 0.004 s timestep = 20 ms (50 Hz)."""
    timestep: float | None = None
    """Physics timestep override, s; ``None`` keeps the MJCF's 0.004 s."""
    max_qvel: float = 1000.0
    """A ``|qvel|`` entry above this (m/s or rad/s), a NaN, or a MuJoCo bad-state warning
    (mjWARN_BADQPOS/QVEL/QACC) ends the episode as ``"diverged"``."""


@dataclass(frozen=True)
class ControlConfig:
    """How actions in [-1, 1] become PD position targets (legs) and velocity targets (wheels)."""

    action_scale: float | tuple[float, ...] | None = None
    """Leg target offset per unit action, rad (one value, or 12 in joint order). ``None``
    (default) picks per joint the distance from the default pose to its farther joint limit,
    so that |a| <= 1 reaches the whole joint range, which flips and handstands need (Go2:
    hip 1.05, front thigh 2.59, rear thigh 3.64, calf 0.96; Go2-W: 1.05, 2.69, 3.74, 1.22).
    DeepMimic-style controllers likewise bound actions by the joint limits. Targets are
    clipped to the joint range."""
    reference_feedforward: bool = False
    """Legs: target = reference joint angles of the next control step + residual_action_scale
    * a instead of default pose + action_scale * a."""
    residual_action_scale: float | tuple[float, ...] = 0.5
    """Leg target offset per unit action with ``reference_feedforward``, rad."""
    wheel_action_scale: float | None = None
    """Wheel velocity target per unit action, rad/s; ``None`` = the wheel velocity limit
    (30.1 rad/s, 2.6 m/s rim speed), since skating and wheelie skills need > 17 rad/s
    (robot_lab's flat-ground 5.0 is too slow for them). Targets are clipped to the limit."""
    wheel_feedforward: bool = False
    """Wheels: target = reference wheel velocity + wheel_action_scale * a."""


@dataclass(frozen=True)
class RewardConfig:
    """Reward weights and kernel scales: r = sum w_m exp(-k_m e_m) + sum w_n c_n.

    Where the imitation defaults come from: MimicKit's DeepMimic env
    (``xbpeng/MimicKit:mimickit/envs/deepmimic_env.py``, ``compute_reward``) with the weights
    and scales of its env configs: pose w 0.5 / k 0.25, DoF velocity 0.1 / 0.01, root pose
    0.15 / 5, root velocity 0.1 / 1, key bodies 0.15 / 10 (pose scale, pose weight and root
    velocity weight are the same in all of MimicKit's env configs, Go2 included; its
    ``deepmimic_go2_env.yaml`` itself was not readable offline). MimicKit's root terms are
    products, exp(-5 (e_pos + 0.1 e_rot)) and exp(-1 (e_vel + 0.1 e_angvel)); split into the
    paper's separate kernels each factor keeps its scale (5 and 0.5, 1 and 0.1) and half of
    the weight, so the imitation weights still sum to 1 (the maximum imitation reward).
    These scales are lenient (DeepMimic's paper uses k = 2 for pose): a robot standing still
    (the zero action) next to the built-in 0.6 m/s Go2 trot, pose-deviation endings off,
    earns an imitation reward per step of 0.83 over its first 10 steps, 0.79 over 35 (0.7 s,
    when the default 0.5 m deviation ending stops it), 0.76 over 100 and still 0.75 over the
    whole 20 s episode (of 1.0), so early termination, not the kernels, is what makes lagging
    behind costly.

    Regularizers follow legged_gym's reward scales (action_rate -0.01, dof_acc -2.5e-7, soft
    limits as fractions of the ranges); legged_gym's Go2 joint-position-limit weight is -10
    at a 0.9 soft limit, here -1 at 0.95 because flips and handstands work near the limits,
    and the joint-velocity weight is small because flips reach 15 rad/s.
    """

    joint_pos_weight: float = 0.5
    """Weight of the joint-position kernel (MimicKit's pose term)."""
    joint_pos_scale: float = 0.25
    """e = sum over the 12 leg joints of squared angle errors, rad^2."""
    joint_vel_weight: float = 0.1
    """Weight of the joint-velocity kernel."""
    joint_vel_scale: float = 0.01
    """e = sum of squared velocity errors over leg joints (and wheels on Go2-W), (rad/s)^2."""
    root_pos_weight: float = 0.075
    """Weight of the base-position kernel (half of MimicKit's root-pose weight)."""
    root_pos_scale: float = 5.0
    """e = squared base position error, world frame, m^2."""
    root_rot_weight: float = 0.075
    """Weight of the base-orientation kernel (the other half of the root-pose weight)."""
    root_rot_scale: float = 0.5
    """e = squared base orientation error angle, rad^2."""
    root_lin_vel_weight: float = 0.05
    """Weight of the base linear-velocity kernel (half of MimicKit's root-velocity weight)."""
    root_lin_vel_scale: float = 1.0
    """e = squared base linear velocity error, world frame, (m/s)^2."""
    root_ang_vel_weight: float = 0.05
    """Weight of the base angular-velocity kernel (the other half)."""
    root_ang_vel_scale: float = 0.1
    """e = squared base angular velocity error, world frame, (rad/s)^2."""
    end_effector_weight: float = 0.15
    """Weight of the end-effector kernel."""
    end_effector_scale: float = 10.0
    """e = sum over the 4 end effectors of squared errors of their position relative to the
    base, world frame, m^2 (MimicKit's key-body term)."""

    action_rate_weight: float = -0.01
    """c = sum (a_t - a_{t-1})^2 (legged_gym's action_rate)."""
    joint_vel_cost_weight: float = -1e-5
    """c = sum of squared leg joint velocities, (rad/s)^2 (small: flips reach 15 rad/s)."""
    joint_acc_weight: float = -2.5e-7
    """c = sum of squared leg joint accelerations over a control step, (rad/s^2)^2."""
    joint_pos_limit_weight: float = -1.0
    """c = sum of leg joint angles beyond the soft range, rad."""
    joint_vel_limit_weight: float = -0.1
    """c = sum of leg joint speeds beyond the soft velocity limit, rad/s."""
    torque_limit_weight: float = -0.01
    """c = sum of leg actuator torques beyond the soft torque limit, N m."""
    soft_joint_pos_limit: float = 0.95
    """Fraction of each joint range (about its centre) inside which no cost accrues."""
    soft_joint_vel_limit: float = 0.9
    """Fraction of the motor velocity limits inside which no cost accrues."""
    soft_torque_limit: float = 0.9
    """Fraction of the motor torque limits inside which no cost accrues."""


@dataclass(frozen=True)
class TerminationConfig:
    """When an episode ends (reasons in ``info["termination_reason"]``)."""

    episode_length_s: float = 20.0
    """Truncation (``"timeout"``) after this many seconds of simulated time."""
    fall_contact: bool = True
    """End with ``"fell"`` when a base (trunk, head) or thigh geom touches the ground."""
    hip_contact: bool = False
    """Also count hip-body geoms as a fall."""
    max_root_pos_error: float | None = 0.5
    """End with ``"pose_deviation"`` when the base is farther than this from the reference, m
    (MimicKit's pose_termination_dist is 1.0 for whole bodies); ``None`` disables."""
    max_root_rot_error: float | None = 1.0
    """End with ``"pose_deviation"`` when the base orientation error exceeds this, rad;
    ``None`` disables."""
    grace_steps: int = 1
    """Falls and pose deviations are not checked during this many first steps (MimicKit's
    compute_done skips the first step, when an RSI pose may start in contact)."""


@dataclass(frozen=True)
class RandomizationConfig:
    """Domain randomization, re-sampled at every reset. A range of ``None`` disables that one."""

    enabled: bool = False
    """Master switch (``MimicEnv(randomize=True)`` sets it); also switches observation noise
    on unless ``noise.enabled`` is set explicitly."""
    friction_range: Range | None = (0.4, 1.25)
    """Sliding friction of the floor and the end-effector geoms ~ U(lo, hi) (legged_gym
    0.5-1.25, Playground Go2 0.4-1.0); the end effectors' contacts use it (priority 1)."""
    base_mass_offset_range: Range | None = (-1.0, 2.0)
    """Added base mass ~ U(lo, hi) kg, inertia scaled alike (legged_gym added_mass)."""
    link_mass_scale_range: Range | None = (0.9, 1.1)
    """Every other link's mass and inertia scaled by its own U(lo, hi) (Playground)."""
    motor_strength_range: Range | None = (0.9, 1.1)
    """All actuator torque limits (forcerange) scaled by one U(lo, hi)."""
    kp_scale_range: Range | None = (0.8, 1.2)
    """Leg PD stiffness kp scaled by one U(lo, hi)."""
    kd_scale_range: Range | None = (0.8, 1.2)
    """Leg PD damping kd scaled by one U(lo, hi)."""
    push_interval_s: Range | None = (2.0, 5.0)
    """Time between random pushes ~ U(lo, hi) s; ``None`` disables pushes."""
    push_velocity: float = 0.5
    """Each push adds U(-v, v) m/s to the base x and y velocity (legged_gym max_push_vel_xy 1)."""


@dataclass(frozen=True)
class NoiseConfig:
    """Uniform observation noise U(-s, s) on the proprioceptive channels (legged_gym scales)."""

    enabled: bool | None = None
    """``None`` follows ``randomization.enabled``."""
    root_quat: float = 0.02
    """Base orientation quaternion, per component."""
    projected_gravity: float = 0.05
    """Gravity direction in the base frame (a unit vector), per component."""
    root_ang_vel: float = 0.2
    """rad/s."""
    joint_pos: float = 0.01
    """rad."""
    joint_vel: float = 1.5
    """rad/s (wheel velocities too)."""


@dataclass(frozen=True)
class ObservationConfig:
    """Observation contents (channels and sizes are listed in ``env.obs_layout``)."""

    mode: Literal["teacher", "student", "dict"] = "teacher"
    """``"teacher"``: proprio + goal + privileged; ``"student"``: deployable channels + history;
    ``"dict"``: {"privileged", "student", "teacher"} (sorted keys)."""
    history_length: int = 50
    """Student proprioceptive history, control steps (the paper's H = 50)."""
    lookahead_steps: tuple[int, ...] = (1, 5, 10)
    """Privileged future-reference lookahead, control steps ahead of the current time."""


@dataclass(frozen=True)
class ReferenceConfig:
    """How the reference is played."""

    init_phase: Literal["random", "zero"] = "random"
    """Reference state initialization at a random control step of the reference (DeepMimic
    RSI) or at phase 0."""


@dataclass(frozen=True)
class RenderConfig:
    """Offscreen ``rgb_array`` rendering."""

    width: int = 640
    """Image width, px (at most the model's offscreen buffer width)."""
    height: int = 480
    """Image height, px (at most the model's offscreen buffer height)."""
    camera_distance: float = 1.6
    """Tracking camera distance from the base, m."""
    camera_elevation: float = -20.0
    """deg."""
    camera_azimuth: float = 135.0
    """deg."""
    ghost: bool = True
    """Draw a translucent ghost of the reference pose."""
    ghost_rgba: tuple[float, float, float, float] = (0.2, 0.85, 0.3, 0.35)
    """Colour and opacity of the ghost, RGBA in [0, 1]."""


@dataclass(frozen=True)
class MimicEnvConfig:
    """All tunables of :class:`~mimic_envs.envs.MimicEnv`, one sub-config per group."""

    sim: SimConfig = field(default_factory=SimConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    termination: TerminationConfig = field(default_factory=TerminationConfig)
    randomization: RandomizationConfig = field(default_factory=RandomizationConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    observation: ObservationConfig = field(default_factory=ObservationConfig)
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    render: RenderConfig = field(default_factory=RenderConfig)

    def __post_init__(self) -> None:
        validate(self)

    @property
    def noise_enabled(self) -> bool:
        """Whether observation noise is on (``noise.enabled``, else ``randomization.enabled``)."""
        if self.noise.enabled is None:
            return self.randomization.enabled
        return self.noise.enabled

    def replace(self, **overrides: Any) -> MimicEnvConfig:
        """A copy with overrides applied (same forms as :func:`make_config`)."""
        return make_config(self, **overrides)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """Nested plain dict (for logging the run's configuration)."""
        return dataclasses.asdict(self)


GROUPS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(MimicEnvConfig))


ENV_KEYWORDS: tuple[str, ...] = (
    "obs_mode", "randomize", "reference", "robot", "skill", "render_mode", "config", "num_threads"
)  # fmt: skip
"""The keyword arguments of ``MimicEnv`` other than config overrides (the error for an unknown
key names them and suggests the closest; a test checks them against the signature)."""
VECTOR_ENV_KEYWORDS: tuple[str, ...] = (
    *ENV_KEYWORDS, "num_envs", "autoreset_mode", "backend", "device", "max_episode_steps"
)  # fmt: skip
"""The keyword arguments of ``MimicVecEnv`` other than config overrides."""
_FIELDS_HINT = "config fields as group__field, e.g. reward__joint_pos_weight"


def valid_keys(group: str | None = None) -> list[str]:
    """Every ``group__field`` override key (of one group, if given)."""
    out = []
    for g in dataclasses.fields(MimicEnvConfig):
        if group is None or g.name == group:
            out += [f"{g.name}__{f.name}" for f in dataclasses.fields(g.default_factory())]
    return out


def close_matches(word: str, candidates: typing.Iterable[str], n: int = 3) -> list[str]:
    """Up to ``n`` candidates close to ``word`` (difflib), only those about as close as the best."""
    candidates = list(candidates)
    found = difflib.get_close_matches(word, candidates, n=n, cutoff=0.6)
    if not found:
        return []
    ratio = [difflib.SequenceMatcher(None, word, c).ratio() for c in found]
    return [c for c, r in zip(found, ratio, strict=True) if r >= ratio[0] - 0.1]


def did_you_mean(names: typing.Sequence[str]) -> str:
    """``"did you mean 'a'?"``, ``"did you mean 'a' or 'b'?"``, ...; ``""`` for no names."""
    if not names:
        return ""
    quoted = [repr(n) for n in names]
    alternatives = quoted[0] if len(quoted) == 1 else f"{', '.join(quoted[:-1])} or {quoted[-1]}"
    return f"did you mean {alternatives}?"


def unknown_key_message(
    key: str, keywords: typing.Sequence[str] = ENV_KEYWORDS, target: str | None = None
) -> str:
    """The one-line error for an override ``key`` that is no config key.

    Args:
        key: the keyword as the user passed it (``group__field`` for the group-dict form).
        keywords: the constructor's own keyword arguments, suggested along with config keys.
        target: what was being made (an env id), named in the message.
    """
    head = f"unexpected keyword argument {key!r}" + (f" for {target}" if target else "")
    group, sep, name = key.partition("__")
    term_key = _term_key(name if sep and group == "reward" else key)
    if term_key is not None:  # a reward term's name: its fields are not always named alike
        return (
            f"{head}; did you mean {term_key!r}? (reward term names are not config keys; "
            "mimic_envs.envs.rewards.markdown_table lists every term's config keys)"
        )
    if sep and group in GROUPS:
        fields = [f.name for f in dataclasses.fields(getattr(MimicEnvConfig(), group))]
        close = close_matches(name, fields)
        if close:
            return (
                f"{head}; {did_you_mean([f'{group}__{n}' for n in close])} ({group!r} has no "
                f"field {name!r}; list all {len(fields)} with "
                f"mimic_envs.envs.config.valid_keys({group!r}))"
            )
        return (
            f"{head}: {group!r} has no field {name!r}; valid fields of {group!r} are: "
            + ", ".join(f"{group}__{n}" for n in fields)
        )
    if key in keywords:  # a constructor argument handed to make_config itself
        return f"{head}: {key} is an argument of the env, not a config key ({_FIELDS_HINT})"
    fields = {k: k.partition("__")[2] for k in valid_keys()}  # a bare field name: width
    close = (
        [k for k, f in fields.items() if f == key]
        or close_matches(key, [*keywords, *fields])
        or [k for k, f in fields.items() if f in close_matches(key, sorted(set(fields.values())))]
    )
    hint = f"; {did_you_mean(close)}" if close else ""
    listed = f"keywords: {', '.join(keywords)}; " if keywords else ""
    return f"{head}{hint} ({listed}{_FIELDS_HINT}; valid groups are {', '.join(GROUPS)})"


def _term_key(name: str) -> str | None:
    """The config key a reward term's name means (``cost_joint_vel_weight`` ->
    ``reward__joint_vel_cost_weight``), or None."""
    from mimic_envs.envs.rewards import term_config_key  # rewards imports this module

    return term_config_key(name)


def check_keys(
    overrides: dict[str, Any],
    keywords: typing.Sequence[str] = ENV_KEYWORDS,
    target: str | None = None,
) -> None:
    """Raise :class:`UnknownConfigKeyError` (:func:`unknown_key_message`) for the first
    override that is no ``group__field`` key; overrides in any :func:`make_config` form."""
    for key in flatten_overrides(overrides):
        group, _, name = key.partition("__")
        if group not in GROUPS or name not in {
            f.name for f in dataclasses.fields(getattr(MimicEnvConfig(), group))
        }:
            raise UnknownConfigKeyError(unknown_key_message(key, keywords, target))


def check_value(label: str, key: str, value: Any) -> Any:
    """``value`` checked (and coerced) as config key ``key``; a wrong one raises
    :class:`ConfigValueTypeError` naming ``label``, the argument the user passed."""
    group, _, name = key.partition("__")
    hint = typing.get_type_hints(type(getattr(MimicEnvConfig(), group)))[name]
    return _coerce(key, value, hint, label)


def make_config(
    config: MimicEnvConfig | dict[str, Any] | None = None, **overrides: Any
) -> MimicEnvConfig:
    """Build a config from a base (config object, nested dict or ``None``) and overrides.

    Args:
        config: the starting point; ``None`` means all defaults.
        **overrides: ``group__field=value`` keys, or ``group={field: value}`` dicts.

    Raises:
        UnknownConfigKeyError: an unknown group or field (the message suggests the closest).
        TypeError: a value of the wrong type.
    """
    if config is None:
        config = MimicEnvConfig()
    elif isinstance(config, dict):
        nested = config
        config = MimicEnvConfig()
        overrides = {**flatten_overrides(nested), **overrides}
    elif not isinstance(config, MimicEnvConfig):
        raise ConfigValueTypeError(
            f"config must be a MimicEnvConfig, a nested dict or None, got {type(config).__name__}"
        )
    flat = flatten_overrides(overrides)
    for key in flat:  # an env's own argument, given to make_config: say so
        if key in VECTOR_ENV_KEYWORDS:
            raise UnknownConfigKeyError(unknown_key_message(key, VECTOR_ENV_KEYWORDS))
    check_keys(flat, keywords=())  # make_config takes config keys only: suggest only those
    per_group: dict[str, dict[str, Any]] = {}
    for key, value in flat.items():
        group, _, name = key.partition("__")
        per_group.setdefault(group, {})[name] = value
    updates = {}
    for group, values in per_group.items():
        sub = getattr(config, group)
        hints = typing.get_type_hints(type(sub))
        coerced = {n: _coerce(f"{group}__{n}", v, hints[n]) for n, v in values.items()}
        updates[group] = dataclasses.replace(sub, **coerced)
    return dataclasses.replace(config, **updates)


def flatten_overrides(d: dict[str, Any]) -> dict[str, Any]:
    """``d`` with every ``group={field: value}`` entry spelled as ``group__field`` keys; other
    keys (``group__field`` overrides, the env's own arguments) as they are.

    ``reference`` is both a group and the env's reference argument (a file or a
    :class:`~mimic_envs.references.Reference`): only a dict or config object is the group."""
    out: dict[str, Any] = {}
    for key, value in d.items():
        is_group_value = isinstance(value, dict) or dataclasses.is_dataclass(value)
        if key in ENV_KEYWORDS and not is_group_value:
            out[key] = value
        elif "__" not in key and key in GROUPS:
            if dataclasses.is_dataclass(value):
                value = dataclasses.asdict(value)
            if not isinstance(value, dict):
                raise ConfigValueTypeError(
                    f"config group {key!r} must be given as a dict of its fields, "
                    f"got {type(value).__name__}"
                )
            for name, v in value.items():
                out[f"{key}__{name}"] = v
        else:
            out[key] = value
    return out


def _coerce(key: str, value: Any, hint: Any, label: str | None = None) -> Any:
    """Check ``value`` against a field's annotation; lists become tuples, ints floats.
    The error names ``label`` (the argument passed) if given, else ``config <key>``."""
    ok, out = _match(value, hint)
    if not ok:
        label = label or f"config {key}"
        if typing.get_origin(hint) is Literal:  # choices: list them, suggest the closest
            choices = typing.get_args(hint)
            close = close_matches(value, map(str, choices)) if isinstance(value, str) else []
            hint_ = f" ({did_you_mean(close)})" if close else ""
            raise ConfigValueTypeError(
                f"{label} must be one of {', '.join(map(repr, choices))}; got {value!r}{hint_}"
            )
        raise ConfigValueTypeError(f"{label} must be {_describe(hint)}, got {value!r}")
    return out


def _match(value: Any, hint: Any) -> tuple[bool, Any]:
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        for a in args:
            ok, out = _match(value, a)
            if ok:
                return True, out
        return False, value
    if origin is Literal:
        return value in args, value
    if hint is type(None):
        return value is None, value
    # numpy scalars (np.True_, np.int64, np.float32: what numpy code hands over) count as
    # Python's and become them
    if hint is bool:
        ok = isinstance(value, bool | np.bool_)
        return ok, bool(value) if ok else value
    if hint is int:
        ok = isinstance(value, int | np.integer) and not isinstance(value, bool)
        return ok, int(value) if ok else value
    if hint is float:
        ok = isinstance(value, int | float | np.integer | np.floating)
        ok = ok and not isinstance(value, bool)
        return ok, float(value) if ok else value
    if hint is str:
        return isinstance(value, str), value
    if origin is tuple:
        if not isinstance(value, tuple | list):
            return False, value
        if len(args) == 2 and args[1] is Ellipsis:
            items = [_match(v, args[0]) for v in value]
        elif len(args) == len(value):
            items = [_match(v, a) for v, a in zip(value, args, strict=True)]
        else:
            return False, value
        if all(ok for ok, _ in items):
            return True, tuple(v for _, v in items)
        return False, value
    return isinstance(value, hint), value


def _describe(hint: Any) -> str:
    if isinstance(hint, type):  # plain classes print as <class 'float'> otherwise
        return hint.__name__
    return str(hint).replace("typing.", "")
