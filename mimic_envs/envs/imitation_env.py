"""`MimicEnv`: DeepMimic-style imitation of a reference trajectory by a Go2 / Go2-W in MuJoCo."""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.envs.registration import EnvSpec

from mimic_envs import references, robots
from mimic_envs.envs.config import (
    ENV_KEYWORDS,
    VECTOR_ENV_KEYWORDS,
    MimicEnvConfig,
    check_keys,
    check_value,
    make_config,
)
from mimic_envs.envs.core import MimicCore, refuse_copy
from mimic_envs.envs.endings import REASONS
from mimic_envs.envs.env_docstring import fill_docstring
from mimic_envs.envs.registration import warn_id_mismatch
from mimic_envs.references import Reference


class MimicEnv(gym.Env):
    r"""Imitate a kinematic reference trajectory with a simulated Unitree Go2 or Go2-W.

    ## Description
    ``MimicEnv`` is the N = 1 view of the batched core that ``gym.make_vec`` runs for N
    robots (:class:`~mimic_envs.envs.MimicVecEnv`); every reward term and observation channel
    is one named function in :mod:`~mimic_envs.envs.rewards` / :mod:`~.observations`, and the
    tables below are generated from those declarations.
    Goal-conditioned motion imitation after DeepMimic (Peng et al. 2018), as in the MimicAgent
    paper: a policy drives the robot's PD-controlled joints (and the Go2-W's wheels) so that
    the simulated motion follows a reference trajectory from the registry (or any ``.npz``
    file). MuJoCo simulates at the model's 0.004 s timestep; the policy acts at 50 Hz
    (``frame_skip = 5``). Cyclic references (a trot) loop forever, each cycle shifted by the
    reference's root offset so that the robot keeps travelling; non-cyclic ones (a flip) end
    the episode when they end. ``env.unwrapped.model`` / ``.data`` are the MuJoCo model and
    data, ``.frame_skip`` the physics steps per control step, ``.robot_spec`` the
    :class:`~mimic_envs.robots.RobotSpec` and ``.reference`` the
    :class:`~mimic_envs.references.Reference`. The reference is resampled once at the control
    rate (:class:`~mimic_envs.envs.reference_track.ReferenceTrack`); ``step()`` only indexes.
    Beyond the Gymnasium API: ``reference_target(offset)`` returns the (cycle-shifted) target
    state, ``set_state_from_reference(offset)`` writes it into the simulation, and
    ``playback_step()`` advances one step with the robot following the reference kinematically
    (no physics), which earns the maximum imitation reward.

    ## Action Space
    ``Box(-1, 1, (12,))`` for Go2, ``(16,)`` for Go2-W, float32. Out-of-range values are
    clipped; NaN entries are replaced by 0 and the step's ``info["action_nan"]`` is True (the
    simulation never sees a NaN). Joint order is the robot spec's.

    | index | actuator (MJCF) | joint | maps to | unit |
    |---|---|---|---|---|
    | 0-11 | ``FL_hip`` ... ``RR_calf`` | hinge, FL FR RL RR x hip thigh calf | PD target | rad |
    | 12-15 | ``FL_wheel`` ... ``RR_wheel`` (Go2-W) | hinge, continuous | velocity target | rad/s |

    Legs: ``q* = q_default + s_j a_j``, clipped to the joint range; the MJCF position
    actuators apply ``tau = kp (q* - q) - kd dq`` (kp 40, kd 1) at every physics step, clipped
    to the torque limits (hip, thigh 23.7, calf 45.43 N m). ``s_j`` defaults to the distance
    from the default pose to the farther joint limit (hip 1.05, front thigh 2.59 / 2.69, rear
    thigh 3.64 / 3.74, calf 0.96 / 1.22 rad on Go2 / Go2-W), because flips and handstands use
    the whole range. Wheels: ``w* = s_w a`` with ``s_w`` = the 30.1 rad/s limit.
    ``control__reference_feedforward=True`` makes legs ``q* = q_ref + 0.5 a`` and
    ``control__wheel_feedforward=True`` wheels ``w* = w_ref + s_w a``.

    ## Observation Space
    ``Box(-inf, inf, (N,), float32)``: teacher N = {teacher_sizes},
    student {student_sizes}; ``obs_mode="dict"`` gives
    ``Dict(privileged ({privileged_size}), student, teacher)`` (keys sorted, as Gymnasium's
    ``Dict`` sorts them; the observations and ``obs_layout`` use the same order).
    ``env.unwrapped.obs_layout`` maps every channel to its slice. Frames: "body" is the base
    frame, "ref" the reference base frame; quaternions (w, x, y, z). The goal block describes
    the reference one control step ahead (the target the next action is rewarded against);
    the lookahead rows are {lookahead} steps ahead (``observation__lookahead_steps``). Values
    are raw physical quantities.

    {observation_table}

    The history holds the student proprio frames ({frame_sizes} values) of the
    previous {history} control steps, oldest first, filled with the first frame at reset. With
    observation noise on, the proprio channels (and so the history) carry uniform noise.

    ## Rewards
    ``r = sum_m w_m exp(-k_m e_m) + sum_n w_n c_n``. Every weighted term is in
    ``info["reward_terms"]`` and they sum to the reward exactly. Defaults follow MimicKit's
    DeepMimic env (see :class:`~mimic_envs.envs.config.RewardConfig`); the table's config
    keys set each term's weight and scale (they do not always follow the term's name).

    {reward_table}

    Exact tracking earns the maximum imitation reward, ``env.unwrapped.max_imitation_reward``
    (1.0 by default). ``info["tracking_errors"]`` gives this step's errors, under the paper's
    names but not its figures: ``E_RP`` (norm, m), ``E_RR`` (angle, rad), ``E_JR`` (mean abs,
    rad), ``E_JV`` (mean abs, legs + wheels, rad/s), ``E_LV`` (norm, m/s) and ``E_AV`` (norm,
    rad/s). The paper's E_* are mean *squared* errors over an episode (m^2, rad^2, ...):
    ``mimic eval`` reports those (:mod:`mimic_envs.evaluation`), and these per-step figures'
    episode means as ``E_RP_norm``, ``E_RR_angle``, ``E_JR_mae``, ``E_JV_mae``,
    ``E_LV_norm``, ``E_AV_norm``.

    ## Starting State
    Reference state initialization: base pose and velocity (world linear, body angular),
    joint angles and velocities and wheel speeds of the reference at a random control step
    of it (``reference__init_phase="random"``), at phase 0 (``"zero"``), or at
    ``reset(options={"phase": phi})``. Randomized model parameters are re-sampled at every
    reset from ``self.np_random``, so ``reset(seed=...)`` reproduces an episode exactly.

    ## Episode End
    ``info["termination_reason"]`` is one of:

    {endings}
    - ``None``: the episode goes on.

    Falls and pose deviations are not checked on the first step after a reset. The env
    truncates itself at the timeout, so its spec has no ``max_episode_steps``; a wrapper that
    needs the horizon (``TimeAwareObservation``) takes ``gym.make(id,
    max_episode_steps=round(episode_length_s / dt))`` (1000 steps by default), and a shorter
    ``max_episode_steps`` truncates with ``termination_reason`` None. ``gym.make`` hands
    ``max_episode_steps`` to its ``TimeLimit`` wrapper only (the env never sees it), so a
    longer one still ends at the env's own timeout: for episodes of K steps pass
    ``termination__episode_length_s=K * dt`` (``gym.make(id, termination__episode_length_s=40,
    max_episode_steps=2000)``). ``gym.make_vec(id, num_envs=N, max_episode_steps=K)`` (the
    vector entry point) sets the timeout itself.

    ## Arguments
    | argument | type | default | description |
    |---|---|---|---|
    | robot | str or None | None | ``"go2"`` / ``"go2w"``; with ``skill``, a registered one |
    | skill | str or None | None | CamelCase skill name in the reference registry |
    | reference | Reference, path or None | None | a reference object or ``.npz`` file |
    | obs_mode | str or None | ``"teacher"`` | ``"teacher"``, ``"student"`` or ``"dict"`` |
    | render_mode | str or None | None | ``"rgb_array"`` for offscreen frames |
    | randomize | bool or None | off | domain randomization and observation noise |
    | config | MimicEnvConfig, dict or None | None | the full configuration |
    | \*\*overrides | | | ``group__field=value`` or ``group={...}`` (:mod:`.config`) |

    ## Version History
    - v0: initial version.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 50}
    _spec: EnvSpec | None = None

    def __init__(
        self,
        robot: str | None = None,
        skill: str | None = None,
        reference: Reference | str | Path | None = None,
        *,
        obs_mode: str | None = None,
        render_mode: str | None = None,
        randomize: bool | None = None,
        config: MimicEnvConfig | dict[str, Any] | None = None,
        **overrides: Any,
    ) -> None:
        self.check_render_mode(render_mode)
        num_threads = overrides.pop("num_threads", 1)
        if "backend" in overrides or "device" in overrides:
            raise ValueError(
                "backend= and device= select the physics of the batched env: gym.make_vec(id, "
                'num_envs=N, vectorization_mode="vector_entry_point", backend="warp", ...)'
            )
        if "num_envs" in overrides:
            raise ValueError(
                "num_envs= makes a batched env: gym.make_vec(id, num_envs=N, "
                'vectorization_mode="vector_entry_point"); gym.make makes one robot'
            )
        args = (robot, skill, reference, obs_mode, randomize, config, overrides)
        core = build_core(*args, 1, num_threads, keywords=ENV_KEYWORDS)
        self.attach(core, render_mode)

    # ---------------------------------------------------------------------- construction
    @classmethod
    def check_render_mode(cls, render_mode: str | None) -> None:
        """ValueError unless ``render_mode`` is None or one of ``metadata["render_modes"]``."""
        if render_mode is not None and render_mode not in cls.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")

    def attach(self, core: MimicCore, render_mode: str | None) -> None:
        """Make ``core`` (N = 1) this env's: its spaces, spec and render state (a subclass that
        builds a core of its own, as the Eureka envs do, calls this)."""
        self.core = core
        self.config = core.config
        self.render_mode = render_mode
        self.reference = core.reference
        self.robot_spec = core.spec
        self.frame_skip = core.frame_skip
        self.leg_action_scale = core.actions.leg_action_scale
        """Leg target offset per unit action in use, rad (12,)."""
        self.action_space, self.observation_space = self.spaces_of(core)
        self.metadata = self.metadata_of(core)
        self._data = mujoco.MjData(core.backend.models[0])
        self._data_live = False
        self._renderer: Any = None

    @classmethod
    def metadata_of(cls, core: MimicCore) -> dict[str, Any]:
        """The env's ``metadata``: the class's, with ``render_fps`` the control rate of
        ``core``'s config (Gymnasium's video wrappers play at it)."""
        fps = 1.0 / core.dt
        fps = round(fps) if abs(fps - round(fps)) < 1e-6 else fps  # 50, not 49.99999999999999
        return {**cls.metadata, "render_fps": fps}

    @staticmethod
    def spaces_of(core: MimicCore) -> tuple[spaces.Box, spaces.Space]:
        """(action space, observation space) of one robot of ``core``."""
        lay = core.layouts
        action = spaces.Box(-1.0, 1.0, (core.actions.num_actions,), dtype=np.float32)
        sizes = {"teacher": lay.teacher_size, "student": lay.student_size,
                 "privileged": len(lay.privileged_index)}  # fmt: skip
        boxes = {k: spaces.Box(-np.inf, np.inf, (n,), dtype=np.float32) for k, n in sizes.items()}
        mode = core.config.observation.mode
        return action, spaces.Dict(boxes) if mode == "dict" else boxes[mode]

    @staticmethod
    def layout_of(core: MimicCore) -> dict[str, slice] | dict[str, dict[str, slice]]:
        """Channel name -> slice of one observation of ``core`` (dict mode: one map per key)."""
        lay, mode = core.layouts, core.config.observation.mode
        if mode == "dict":  # keys in the observation space's (sorted) order
            return {"privileged": dict(lay.privileged), "student": dict(lay.student),
                    "teacher": dict(lay.teacher)}  # fmt: skip
        return dict(lay.teacher if mode == "teacher" else lay.student)

    # ------------------------------------------------------------------------ properties
    @property
    def dt(self) -> float:
        """Control period, s (``model.opt.timestep * frame_skip``)."""
        return self.core.dt

    @property
    def model(self) -> mujoco.MjModel:
        """The robot's MuJoCo model; edits take effect at the next ``step()``.

        With randomization off, ``reset()`` leaves the model as it is (a user's own
        system-identification or curriculum edits stay). With it on, every ``reset()``
        rewrites ``geom_friction``, ``body_mass``, ``body_inertia``, ``actuator_gainprm``,
        ``actuator_biasprm`` and ``actuator_forcerange`` (all of each array) with the values
        the model had when the env was made, then samples around them
        (:mod:`.randomization`); edits to those fields last until the next reset, edits to any
        other field stay.
        """
        self.core.check_open()
        return self.core.backend.models[0]

    @property
    def spec(self) -> EnvSpec | None:
        """The spec ``gym.make`` made this env from (None for an env made directly)."""
        return self._spec

    @spec.setter
    def spec(self, value: EnvSpec | None) -> None:
        # gym.make sets it after construction: the first moment the env knows its id
        self._spec = value
        warn_id_mismatch(value)

    @property
    def data(self) -> mujoco.MjData:
        """The MuJoCo data of the robot, brought up to date (``mj_forward``) when read.

        Positions, contacts and everything derived are those of the current state; the
        actuator forces are those of the last physics substep, as after ``mj_step``. Changes
        to its ``qpos`` / ``qvel`` / ``time`` are taken into the simulation by the next
        ``step()`` (read ``env.unwrapped.data`` again after each step: the state lives in the
        env's batched core, and this object is refreshed on access).
        """
        self.core.check_open()
        if not self._data_live:
            self.core.backend.sync_data(0, self._data, self.core.ctrl[0])
            self._data_live = True
        return self._data

    def _take_data(self) -> None:
        """Copy edits made through :attr:`data` into the simulation."""
        if self._data_live:
            self.core.backend.load_data(0, self._data)
            self._data_live = False

    @property
    def max_imitation_reward(self) -> float:
        """Imitation reward of a state matching the reference exactly (sum of imitation weights)."""
        return self.core.params.max_imitation_reward

    @property
    def obs_layout(self) -> dict[str, slice] | dict[str, dict[str, slice]]:
        """Channel name -> slice of the observation (``"dict"`` mode: one map per key)."""
        return self.layout_of(self.core)

    # ------------------------------------------------------------------------ gym interface
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray | dict[str, np.ndarray], dict[str, Any]]:
        """Reset to a reference state (RSI); ``options={"phase": phi}`` picks the start phase."""
        super().reset(seed=seed)
        options = dict(options or {})
        phase = options.pop("phase", None)
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}; the only option is 'phase'")
        core = self.core
        self._data_live = False
        core.rngs[0] = self.np_random
        rows = np.zeros(1, dtype=np.intp)
        core.reset_rows(rows, phase)
        obs = core.observe_rows(rows)
        i = int(core.index[0])
        info = {"phase": float(core.track.phase[i]), "reference_index": i,
                "dr_params": core.dr_params[0].copy()}  # fmt: skip
        return _first(obs), info

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Apply one 50 Hz action, simulate ``frame_skip`` physics steps, score the result."""
        a = np.asarray(action, dtype=np.float64)
        n = self.core.actions.num_actions
        if a.shape != (n,):
            raise ValueError(
                f"action must have shape ({n},) for {self.robot_spec.env_name} "
                f"({self.core.actions.describe_actions()}), got {a.shape}"
            )
        self._take_data()
        return self._single(self.core.step(a.reshape(1, n)))

    def playback_step(self) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Advance one control step with the state set to the reference (no physics).

        The robot follows the reference kinematically, so the step's imitation terms are at
        their maximum (the regularization costs still count: e.g. the joint acceleration from
        a state that was not the reference's); useful to check a reference, the reward and the
        observations, and to render the reference itself. The action counts as zero.
        """
        self._take_data()
        return self._single(self.core.playback_step())

    def _single(self, out: tuple[Any, ...]) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = out
        core = self.core
        info = {
            "reward_terms": _floats(info["reward_terms"]),
            "tracking_errors": _floats(info["tracking_errors"]),
            "termination_reason": REASONS[int(info["termination_reason"][0])],
            "diverged": bool(info["diverged"][0]),
            "action_nan": bool(info["action_nan"][0]),
            "phase": float(info["phase"][0]),
            "cycle": int(core.cycle[0]),
        }
        return _first(obs), float(reward[0]), bool(terminated[0]), bool(truncated[0]), info

    def set_state_from_reference(self, offset: int = 0) -> None:
        """Write the reference state ``offset`` control steps ahead into the simulation.

        Sets the base pose and velocity (world-frame linear, body-frame angular, as MuJoCo's
        free joint expects), the leg joint angles and velocities and the wheel speeds, and
        recomputes the contacts and actuator forces of that state.
        """
        self.core.check_open()
        self._take_data()
        self.core.set_state_from_reference(np.zeros(1, dtype=np.intp), offset)

    __reduce_ex__ = refuse_copy

    def reference_target(self, offset: int = 0) -> dict[str, Any]:
        """The reference state ``offset`` control steps ahead (world frame, cycle offset applied;
        any offset: a cyclic reference continues into earlier and later cycles, a non-cyclic
        one holds its first frame before the start and its last after the end).

        Returns:
            ``base_pos``, ``base_quat``, ``base_lin_vel``, ``base_ang_vel`` (world),
            ``joint_pos``, ``joint_vel`` (legs then wheels), ``ee_pos`` (4, 3) world, ``phase``.
        """
        return reference_target(self.core, 0, offset)

    def render(self) -> np.ndarray | None:
        """An (H, W, 3) uint8 frame (``render_mode="rgb_array"``) with the reference ghost."""
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode; pass render_mode='rgb_array'")
            return None
        if self._renderer is None:
            from mimic_envs.envs.rendering import GhostRenderer

            self._renderer = GhostRenderer(self.model, self.config.render, self.core.base_id)
        data = self.data
        ref = self.reference_target()
        ghost = data.qpos.copy()
        ghost[0:3] = ref["base_pos"]
        ghost[3:7] = ref["base_quat"]
        ghost[self.robot_spec.leg_qpos_adr] = ref["joint_pos"]
        return self._renderer.render(data, ghost)

    def close(self) -> None:
        """Release the renderer, the physics threads and the env's tables and MuJoCo data."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self._data, self._data_live = None, False
        self.core.close()


def reference_target(core: MimicCore, robot: int, offset: int = 0) -> dict[str, Any]:
    """:meth:`MimicEnv.reference_target` of robot ``robot`` of ``core``."""
    core.check_open()
    rows, moves = core.rows_ahead(slice(robot, robot + 1), offset)
    tr, row = core.track, int(rows[0])
    w = tr.world_moved(rows, *moves)
    return {
        "base_pos": w["pos"][0], "base_quat": w["quat"][0],
        "base_lin_vel": w["lin_vel"][0], "base_ang_vel": w["ang_vel"][0],
        "joint_pos": tr.joint_pos[row].copy(), "joint_vel": tr.joint_vel[row].copy(),
        "ee_pos": w["ee_rel"][0] + w["pos"][0], "phase": float(tr.phase[row]),
    }  # fmt: skip


MimicEnv.__doc__ = fill_docstring(MimicEnv.__doc__ or "")


def _floats(values: dict[str, np.ndarray]) -> dict[str, float]:
    """{name: (1,) array} -> {name: float}."""
    return {name: x.item() for name, x in values.items()}


def _first(obs: Any) -> Any:
    if isinstance(obs, dict):
        return {k: v[0] for k, v in obs.items()}
    return obs[0]


def build_core(
    robot: str | None,
    skill: str | None,
    reference: Reference | str | Path | None,
    obs_mode: str | None,
    randomize: bool | None,
    config: MimicEnvConfig | dict[str, Any] | None,
    overrides: dict[str, Any],
    num_envs: int,
    num_threads: int | None,
    backend: str = "mujoco",
    device: str = "cpu",
    *,
    keywords: tuple[str, ...] = VECTOR_ENV_KEYWORDS,
) -> MimicCore:
    """The core for the constructor arguments shared by ``MimicEnv`` and ``MimicVecEnv``.

    ``keywords`` are the calling constructor's own keyword arguments (``MimicEnv`` passes
    ``ENV_KEYWORDS``): an unknown override's error suggests the closest of them and of the
    config keys and names the env id.
    """
    check_keys(overrides, keywords, _target_id(robot, skill))
    if obs_mode is not None:
        check_value("obs_mode", "observation__mode", obs_mode)
    cfg = make_config(config, **overrides)
    if obs_mode is not None:
        cfg = make_config(cfg, observation__mode=obs_mode)
    if randomize is not None:  # checked as a bool: "False" or 0 is no way to say False
        randomize = check_value("randomize", "randomization__enabled", randomize)
        cfg = make_config(cfg, randomization__enabled=randomize)
    ref = _resolve_reference(robot, skill, reference)
    return MimicCore(ref, cfg, num_envs, num_threads, backend, device)


def _target_id(robot: str | None, skill: str | None) -> str | None:
    """The env id that the constructor arguments make, for error messages (None if unknown)."""
    if robot is None:
        return None
    try:
        return references.env_id(robot, skill or "Custom")
    except (ValueError, LookupError, OSError):  # a bad robot name gets its own error later
        return None


def _resolve_reference(
    robot: str | None, skill: str | None, reference: Reference | str | Path | None
) -> Reference:
    """The reference named by the constructor arguments, with errors that say what to pass."""
    name = robots.normalize_name(robot) if robot is not None else None
    if reference is not None:
        ref = reference if isinstance(reference, Reference) else references.load_file(reference)
        if name is not None and ref.robot != name:
            env_name = robots.load(ref.robot).env_name
            raise ValueError(
                f"reference {ref.source} is for robot {ref.robot!r} but the env was made for "
                f"{name!r}; use Mimic{env_name}-Custom-v0 or robot={ref.robot!r}"
            )
        if skill not in (None, "Custom", ref.skill):
            import warnings

            env_name = robots.load(ref.robot).env_name
            warnings.warn(
                f"Mimic{env_name}-{skill}-v0 was given a {ref.skill} reference ({ref.source}): "
                f"the env tracks {ref.skill} though its id says {skill}; make "
                f"Mimic{env_name}-Custom-v0 with it to keep run names honest",
                UserWarning,
                stacklevel=4,
            )
        return ref
    if skill is not None:
        if name is None:
            raise ValueError(f"skill={skill!r} needs robot='go2' or robot='go2w'")
        return references.load(name, skill)
    env_name = robots.load(name).env_name if name else "Go2"
    raise ValueError(
        "no reference given: pass reference=PATH (an .npz file) or a Reference, e.g. "
        f"gym.make('Mimic{env_name}-Custom-v0', reference='my_skill.npz'), or robot= and "
        "skill= of a registered reference (see `mimic list`)"
    )
