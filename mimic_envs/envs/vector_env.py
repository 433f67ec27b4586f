"""`MimicVecEnv`: N robots of one skill in one process, as a Gymnasium vector env.

``gym.make_vec("MimicGo2-Trot-v0", num_envs=64)`` returns it (it is the ``vector_entry_point``
of every Mimic id) and takes the keyword arguments of ``gym.make`` plus ``num_threads``,
``backend`` and ``device`` (``backend="warp", device="cuda:0"``: MuJoCo Warp, observations as
torch tensors on that device; see docs/gpu.md).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium.envs.registration import EnvSpec
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from mimic_envs.envs import rewards
from mimic_envs.envs.config import MimicEnvConfig, TerminationConfig, flatten_overrides
from mimic_envs.envs.core import MimicCore, refuse_copy
from mimic_envs.envs.endings import REASONS
from mimic_envs.envs.imitation_env import MimicEnv, build_core, reference_target
from mimic_envs.envs.reference_track import check_phase
from mimic_envs.envs.registration import warn_id_mismatch
from mimic_envs.references import Reference

_REASON_NAMES = np.array([r or "" for r in REASONS])
SHARED_ATTRIBUTES: tuple[str, ...] = (
    "config", "dt", "frame_skip", "leg_action_scale", "max_imitation_reward", "obs_layout",
    "reference", "render_mode", "robot_spec"
)  # fmt: skip
"""``MimicEnv`` attributes that every robot of a ``MimicVecEnv`` shares
(:meth:`~MimicVecEnv.get_attr` gives them once per robot)."""
PER_ROBOT_ATTRIBUTES: tuple[str, ...] = (
    "action_space", "metadata", "model", "np_random", "np_random_seed", "observation_space"
)  # fmt: skip
"""``MimicEnv`` attributes that :meth:`~MimicVecEnv.get_attr` gives robot by robot."""
_NOT_PER_ROBOT = {  # MimicEnv attributes without a per-robot value here, and what to use
    "spec": "the vector env's own is envs.spec, the id's gym.spec(id)",
    "data": "there is no MjData per robot: get_attr('model') and call('reference_target') "
    'read the robots, vectorization_mode="sync" keeps one MimicEnv (and MjData) per robot',
}
_RENDER_HINT = (
    'gym.make_vec(id, num_envs=N, vectorization_mode="sync", render_mode="rgb_array") renders '
    'every robot (N MimicEnvs), gym.make(id, render_mode="rgb_array") one'
)


def check_num_envs(num_envs: Any) -> int:
    """``num_envs`` as an int >= 1, or a ValueError that says what to pass."""
    if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) or num_envs < 1:
        raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
    return int(num_envs)


class MimicVecEnv(gym.vector.VectorEnv):
    r"""N robots imitating one reference, stepped together (see :class:`MimicEnv` for the task).

    Everything is computed for all robots at once by one core (:mod:`mimic_envs.envs.core`,
    which ``MimicEnv`` runs with N = 1): physics by MuJoCo's multithreaded rollout,
    everything else by array operations. Robot i behaves like a ``gym.make`` env: with the
    same seeds and actions it gives the same physics (bit for bit), observations, rewards,
    terminations and resets (the fused computations of a batch may round differently from
    one robot's in the last bits: within 1e-12, tested); robot i of ``reset(seed=s)`` lives
    the episode of ``gym.make(...).reset(seed=s + i)`` (Gymnasium's convention for vector
    seeds), with its own randomized model.

    ## Autoreset
    ``autoreset_mode`` (also ``metadata["autoreset_mode"]``) is Gymnasium's
    ``AutoresetMode.SAME_STEP`` by default (what SB3 and torchrl expect), or ``NEXT_STEP``
    (``gym.make_vec(..., autoreset_mode="NextStep")``: Gymnasium's own default, which its
    vector observation wrappers such as ``NormalizeObservation`` require):

    - ``SAME_STEP``: when robot i terminates or truncates, ``step`` resets it at once (drawing
      from its own generator) and returns its first observation of the new episode. The last
      observation of the finished episode is in ``info["final_obs"][i]`` and that step's whole
      info in ``info["final_info"]`` (copies; both masked by ``info["_final_obs"]``). Reward,
      terminated and truncated describe the finished step, and so do the step keys of the
      info (``reward_terms``, ``tracking_errors``, ``termination_reason``, ``diverged``,
      ``action_nan``); the state keys (``phase``, ``cycle``, ``reference_index``,
      ``dr_params``) describe the state the returned observation is of: the new episode's.
    - ``NEXT_STEP``: the step that ends robot i's episode returns its last observation, and
      the next ``step`` resets it instead of stepping it (its action is ignored), returning
      its first observation, reward 0, terminated and truncated False, and the reset's info
      row (terms and errors NaN). No ``final_obs`` / ``final_info``.

    Either way robot i draws from its generator exactly what a ``gym.make`` env reset after
    each episode draws. ``reset`` returns an info with the same keys as ``step`` (terms and
    errors NaN), so that libraries which infer fixed info specs (torchrl's ``GymWrapper``)
    read it as is.

    ## Info
    Arrays of shape (N,): ``reward_terms`` and ``tracking_errors`` (dicts of them, as in
    ``MimicEnv``), ``termination_reason`` (strings; ``""`` where ``MimicEnv`` says None),
    ``diverged``, ``action_nan``, ``phase``, ``cycle``, ``reference_index``, and
    ``dr_params`` (N, 7). Every key holds every robot, so there are no ``_key`` masks beside
    them (only ``_final_obs`` / ``_final_info``).

    ## Sub-env attributes
    As ``SyncVectorEnv``: ``get_attr(name)`` gives a tuple with one value per robot of the
    ``MimicEnv`` attributes in :data:`PER_ROBOT_ATTRIBUTES` and :attr:`shared_attributes`
    (:data:`SHARED_ATTRIBUTES`, and a subclass's own: the Eureka envs' reward program);
    ``call("reference_target", offset)`` each robot's target and
    ``call("set_state_from_reference", offset)`` writes it into every robot. ``set_attr`` is
    refused (the robots share one core and configuration: pass the value to ``make_vec``).
    ``np_random_seed`` is the seed of the last ``reset(seed=int)`` (``VectorEnv``'s) and, after
    ``reset(seed=[...])``, the tuple of robot seeds (``SyncVectorEnv``'s; -1 where unknown).

    ## Arguments
    Those of :class:`MimicEnv`, plus ``num_envs`` (N >= 1), ``autoreset_mode`` (above),
    ``max_episode_steps`` (K: episodes time out after K control steps, i.e.
    ``termination__episode_length_s = K * dt``; ``gym.make_vec`` passes it),
    ``num_threads`` (physics threads, 1 .. usable cores; default all of them), ``backend``
    (``"mujoco"``, the default, or ``"warp"``: MuJoCo Warp, installed by the ``gpu`` extra)
    and ``device`` (the Warp backend's ``"cpu"`` or ``"cuda:0"``). With ``backend="warp"``
    observations are float32 torch tensors on ``device``; rewards, terminated, truncated and
    the info stay numpy arrays on the host.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "render_modes": [],
        "autoreset_mode": AutoresetMode.SAME_STEP,
    }
    _spec: EnvSpec | None = None
    shared_attributes: ClassVar[tuple[str, ...]] = SHARED_ATTRIBUTES
    """Attributes every robot shares (:meth:`get_attr`); a subclass adds its own."""

    def __init__(
        self,
        robot: str | None = None,
        skill: str | None = None,
        reference: Reference | str | Path | None = None,
        *,
        num_envs: int = 1,
        autoreset_mode: AutoresetMode | str = AutoresetMode.SAME_STEP,
        num_threads: int | None = None,
        backend: str = "mujoco",
        device: str = "cpu",
        max_episode_steps: int | None = None,
        obs_mode: str | None = None,
        render_mode: str | None = None,
        randomize: bool | None = None,
        config: MimicEnvConfig | dict[str, Any] | None = None,
        **overrides: Any,
    ) -> None:
        n = check_num_envs(num_envs)
        mode = check_autoreset_mode(autoreset_mode)
        if render_mode is not None:
            raise ValueError(f"MimicVecEnv does not render: {_RENDER_HINT}")
        args = (robot, skill, reference, obs_mode, randomize, config, overrides)
        core = build_core(*args, n, num_threads, backend, device)
        if max_episode_steps is not None and max_episode_steps != -1:  # -1: no limit of its own
            set_episode_steps(core, max_episode_steps, config, overrides)
        self.attach(core, mode)

    def attach(
        self, core: MimicCore, autoreset_mode: AutoresetMode = AutoresetMode.SAME_STEP
    ) -> None:
        """Make ``core`` (N robots) this env's: its spaces and spec (a subclass that builds a
        core of its own, as the Eureka envs do, calls this)."""
        self.core = core
        self.num_envs = n = core.num_envs
        self.autoreset_mode = autoreset_mode
        """Where finished episodes go (see "Autoreset"); torchrl reads this attribute."""
        self.metadata = {**type(self).metadata, "autoreset_mode": autoreset_mode}
        self._pending = np.zeros(n, dtype=bool)  # NEXT_STEP: robots to reset at the next step
        self._needs_reset = True
        self.render_mode = None
        probe = MimicEnv.spaces_of(core)
        self.single_action_space, self.single_observation_space = probe
        self.action_space = batch_space(self.single_action_space, n)
        self.observation_space = batch_space(self.single_observation_space, n)
        self.config = core.config
        self.reference = core.reference
        self.robot_spec = core.spec
        self.frame_skip = core.frame_skip
        self.leg_action_scale = core.actions.leg_action_scale
        self._np_random_seed = None
        self._robot_seeds: list[int] = [-1] * n  # -1: unknown (a generator not seeded by reset)

    # ----------------------------------------------------------------------- properties
    @property
    def dt(self) -> float:
        """Control period, s."""
        return self.core.dt

    @property
    def obs_layout(self) -> dict[str, slice] | dict[str, dict[str, slice]]:
        """Channel name -> slice of one robot's observation (as ``MimicEnv.obs_layout``)."""
        return MimicEnv.layout_of(self.core)

    @property
    def max_imitation_reward(self) -> float:
        """Imitation reward of a state matching the reference exactly."""
        return self.core.params.max_imitation_reward

    @property
    def spec(self) -> EnvSpec | None:
        """The spec ``gym.make_vec`` made this env from (None for an env made directly)."""
        return self._spec

    @spec.setter
    def spec(self, value: EnvSpec | None) -> None:
        self._spec = value
        warn_id_mismatch(value)

    # --------------------------------------------------------------------------- gym api
    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset every robot; robot i is seeded with ``seed + i`` (or ``seed[i]``)."""
        n, core = self.num_envs, self.core
        options = dict(options or {})
        phase = options.pop("phase", None)
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}; the only option is 'phase'")
        if phase is not None:
            check_phase(phase)
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, int | np.integer) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(n)]
        elif isinstance(seed, list | tuple | np.ndarray):
            seeds = [int(s) if isinstance(s, np.integer) else s for s in seed]
            if len(seeds) != n:
                raise ValueError(f"reset(seed=...) got {len(seeds)} seeds for {n} robots")
        else:
            raise TypeError(
                f"reset(seed=...) takes an int, a list of {n} ints (or None), or None; got {seed!r}"
            )
        # every seed is checked before any robot's generator changes
        generators = [seeding.np_random(s)[0] if s is not None or core.rngs[i] is None else None
                      for i, s in enumerate(seeds)]  # fmt: skip
        for i, rng in enumerate(generators):
            if rng is not None:
                core.rngs[i] = rng
                self._robot_seeds[i] = -1 if seeds[i] is None else int(seeds[i])
        if isinstance(seed, int | np.integer) and not isinstance(seed, bool):
            self._np_random, self._np_random_seed = seeding.np_random(int(seed))
        elif seed is not None:  # as SyncVectorEnv reports it: one seed per robot
            self._np_random_seed = tuple(self._robot_seeds)
        rows = np.arange(n)
        core.reset_rows(rows, phase)
        self._pending[:] = False
        self._needs_reset = False
        obs = core.observe_rows(rows)
        return obs, self._reset_info()

    def _reset_info(self) -> dict[str, Any]:
        """The step info's keys (terms and errors NaN: no step yet) plus the reset's own."""
        core, n = self.core, self.num_envs
        nan = np.full(n, np.nan)
        return {
            "reward_terms": {k: nan.copy() for k in rewards.TERM_NAMES},
            "tracking_errors": {k: nan.copy() for k in rewards.TRACKING_ERRORS},
            "termination_reason": np.full(n, "", dtype=_REASON_NAMES.dtype),
            "diverged": np.zeros(n, dtype=bool),
            "action_nan": np.zeros(n, dtype=bool),
            "phase": core.track.phase[core.index],
            "cycle": core.cycle.copy(),
            "reference_index": core.index.copy(),
            "dr_params": core.dr_params.copy(),
        }

    def step(self, actions: Any) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every robot; finished robots are reset in the same call (SAME_STEP) or in the
        next one (NEXT_STEP; see "Autoreset")."""
        if self._needs_reset:
            self.core.check_open()  # a closed env says so (ClosedEnvironmentError)
            raise gym.error.ResetNeeded("call reset() before step()")
        if self.autoreset_mode is AutoresetMode.NEXT_STEP:
            return self._step_next(actions)
        core = self.core
        obs, reward, terminated, truncated, info = core.step(actions)
        self._name_reasons(info)
        done = terminated | truncated
        if done.any():
            rows = np.flatnonzero(done)
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in rows.tolist():
                final_obs[i] = _row(obs, i)
            final_info = _info_copy(info)
            core.reset_rows(rows)
            _put_rows(obs, rows, core.observe_rows(rows))
            self._state_keys(info)  # the new episodes' (the step keys stay the finished step's)
            info["final_obs"], info["_final_obs"] = final_obs, done.copy()
            info["final_info"], info["_final_info"] = final_info, done.copy()
        return obs, reward, terminated, truncated, info

    def _step_next(self, actions: Any) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict]:
        """NEXT_STEP: the robots that finished at the last step are reset instead of stepped
        (stepped with the others, drawing nothing, then reset over that step)."""
        core, pending = self.core, self._pending
        frozen = pending.copy() if pending.any() else None
        obs, reward, terminated, truncated, info = core.step(actions, frozen)
        self._name_reasons(info)
        if frozen is not None:
            rows = np.flatnonzero(frozen)
            core.reset_rows(rows)
            _put_rows(obs, rows, core.observe_rows(rows))
            reward[rows] = 0.0
            terminated[rows] = truncated[rows] = False
            for group in ("reward_terms", "tracking_errors"):
                info[group] = {k: v.copy() for k, v in info[group].items()}
                for v in info[group].values():
                    v[rows] = np.nan
            info["termination_reason"][rows] = ""
            info["diverged"][rows] = info["action_nan"][rows] = False
            self._state_keys(info)
        self._pending = terminated | truncated
        return obs, reward, terminated, truncated, info

    def _name_reasons(self, info: dict[str, Any]) -> None:
        """The core's step info as this env's: reasons by name, and the state keys the core
        leaves out (it gives ``phase`` and ``cycle``)."""
        info["termination_reason"] = _REASON_NAMES[info["termination_reason"]]
        info["reference_index"] = self.core.index.copy()
        info["dr_params"] = self.core.dr_params.copy()

    def _state_keys(self, info: dict[str, Any]) -> None:
        """Every state key afresh (after some robots were reset)."""
        core = self.core
        info["phase"] = core.track.phase[core.index]
        info["cycle"] = core.cycle.copy()
        info["reference_index"] = core.index.copy()
        info["dr_params"] = core.dr_params.copy()

    # ------------------------------------------------------------------ sub-env attributes
    def get_attr(self, name: str) -> tuple[Any, ...]:
        """One value per robot of ``MimicEnv`` attribute ``name`` (``SyncVectorEnv.get_attr``):
        ``model`` (the robots share one model unless randomization is on; with
        ``backend="warp"``, host copies whose randomized fields alone reach the device, at
        randomized resets), ``np_random`` and
        ``np_random_seed`` (each robot's generator and seed), ``action_space`` /
        ``observation_space`` (one robot's), or one of :data:`SHARED_ATTRIBUTES`, repeated."""
        n, core = self.num_envs, self.core
        core.check_open()
        per_robot = {
            "model": lambda: tuple(core.backend.models),
            "np_random": lambda: tuple(core.rngs),
            "np_random_seed": lambda: tuple(self._robot_seeds),
            "action_space": lambda: (self.single_action_space,) * n,
            "metadata": lambda: tuple(MimicEnv.metadata_of(core) for _ in range(n)),
            "observation_space": lambda: (self.single_observation_space,) * n,
        }
        if name in per_robot:
            return per_robot[name]()
        if name in self.shared_attributes:
            return (getattr(self, name),) * n
        if name in _NOT_PER_ROBOT:
            raise AttributeError(
                f"{type(self).__name__}.get_attr({name!r}): {_NOT_PER_ROBOT[name]}"
            )
        raise AttributeError(
            f"{type(self).__name__}.get_attr({name!r}): not an attribute of its robots; they "
            f"have {', '.join(sorted((*PER_ROBOT_ATTRIBUTES, *self.shared_attributes)))}"
        )

    def set_attr(self, name: str, values: Any) -> None:
        """Refused: the robots share one core and configuration (see "Sub-env attributes")."""
        raise NotImplementedError(
            f"MimicVecEnv.set_attr({name!r}, ...) is not supported: its robots share one core "
            "and configuration; pass the value to gym.make_vec (e.g. group__field=value). "
            "get_attr('model') gives the MuJoCo models to edit in place: without randomization "
            "all robots share one, with it each reset rewrites the randomized fields"
        )

    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        """``MimicEnv`` method ``name`` called for every robot, one result each
        (``SyncVectorEnv.call``): ``reference_target(offset=0)`` and
        ``set_state_from_reference(offset=0)``; an attribute name gives :meth:`get_attr`."""
        n, core = self.num_envs, self.core
        core.check_open()
        if name == "reference_target":
            return tuple(reference_target(core, i, *args, **kwargs) for i in range(n))
        if name == "set_state_from_reference":
            core.set_state_from_reference(np.arange(n), *args, **kwargs)
            return (None,) * n
        if name in (*PER_ROBOT_ATTRIBUTES, *self.shared_attributes) and not args and not kwargs:
            return self.get_attr(name)
        raise AttributeError(
            f"{type(self).__name__}.call({name!r}): the methods it calls for every robot are "
            "reference_target and set_state_from_reference (attributes: get_attr)"
        )

    def render(self) -> None:
        """Refused: this env does not render (the error names the env that does)."""
        raise NotImplementedError(f"MimicVecEnv does not render: {_RENDER_HINT}")

    __reduce_ex__ = refuse_copy

    def close_extras(self, **kwargs: Any) -> None:
        self._needs_reset = True
        core = getattr(self, "core", None)  # None: __init__ failed before attach (then __del__)
        if core is not None:
            core.close()


def _row(obs: Any, i: int) -> Any:
    if isinstance(obs, dict):
        return {k: _copy(v[i]) for k, v in obs.items()}
    return _copy(obs[i])


def _copy(x: Any) -> Any:
    return x.copy() if isinstance(x, np.ndarray) else x.clone()  # numpy or a torch tensor


def _put_rows(obs: Any, rows: np.ndarray, values: Any) -> None:
    if isinstance(obs, dict):
        for k, v in obs.items():
            v[rows] = values[k]
    else:
        obs[rows] = values


def _info_copy(info: dict[str, Any]) -> dict[str, Any]:
    """The step's info as ``final_info``: copies of its arrays (the state keys of the step's
    own info change for the robots reset in the same step)."""
    return {k: _info_copy(v) if isinstance(v, dict) else v.copy() for k, v in info.items()
            if not k.startswith(("final_", "_final_"))}  # fmt: skip


def set_episode_steps(
    core: MimicCore,
    steps: Any,
    config: MimicEnvConfig | dict[str, Any] | None,
    overrides: dict[str, Any],
) -> None:
    """Make ``core``'s episodes ``steps`` control steps long (``max_episode_steps``), or a
    ValueError when it is no positive int or ``termination__episode_length_s`` was given too
    and means another number of steps."""
    if isinstance(steps, bool) or not isinstance(steps, int | np.integer) or steps < 1:
        raise ValueError(f"max_episode_steps must be an integer >= 1 (or None), got {steps!r}")
    key = "termination__episode_length_s"
    given = {**flatten_overrides(config if isinstance(config, dict) else {}),
             **flatten_overrides(overrides)}  # fmt: skip
    length = core.config.termination.episode_length_s
    explicit = key in given or length != TerminationConfig().episode_length_s
    if explicit and core.episode_steps != steps:
        raise ValueError(
            f"max_episode_steps={steps} and {key}={length:g} disagree ({length:g} s is "
            f"{core.episode_steps} control steps of {core.dt:g} s): pass one of them "
            f"(max_episode_steps=K sets {key}=K*dt)"
        )
    core.set_episode_steps(int(steps))


def check_autoreset_mode(mode: Any) -> AutoresetMode:
    """``mode`` (an ``AutoresetMode`` or its value, e.g. ``"NextStep"``) as one that
    MimicVecEnv implements, or a ValueError naming them."""
    choices = (AutoresetMode.SAME_STEP, AutoresetMode.NEXT_STEP)
    try:
        m = AutoresetMode(mode)
    except ValueError:
        m = None
    if m not in choices:
        raise ValueError(
            f"autoreset_mode must be one of {[c.value for c in choices]} (AutoresetMode."
            f"SAME_STEP / NEXT_STEP), got {mode!r}"
        )
    return m
