"""`EurekaCore`: the Mimic envs' batched core with a reward program and reference-free inputs.

:class:`~mimic_envs.envs.core.MimicCore` runs N robots of one skill: actions to PD targets,
pushes, physics, randomization, falls, divergence, resets. ``EurekaCore`` keeps all of that
and replaces the two things that look at the reference, through the core's two hooks:

* :meth:`EurekaCore.evaluate_reward`: the reward is a reward program's, computed for all N
  robots in **one call** to its isolated child per control step
  (:class:`~reference_gen.eureka.step_reward.IsolatedRewardRunner`) on the step view built by
  :class:`~reference_gen.eureka.env_view.StepViewBuilder`;
* :meth:`EurekaCore.observation_pool`: the observation channels of
  :mod:`reference_gen.eureka.env_observations` (proprioception, the skill clock, the command),
  none of the reference-goal channels.

The reference is still what defines the skill for the env: its first frame is the start state
(``reference__init_phase="zero"``), its duration the skill clock and, for one-off skills, the
episode length; its mean velocity the command. Terminations on deviation from the reference are
off (``termination__max_root_pos_error`` / ``max_root_rot_error`` default to ``None`` here): a
Eureka policy never sees the reference, so it cannot be held to it. The imitation tracking
errors are still computed and reported in ``info["tracking_errors"]`` as diagnostics.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from mimic_envs import robots
from mimic_envs.envs import rewards
from mimic_envs.envs.batch_state import BatchState
from mimic_envs.envs.config import MimicEnvConfig, check_keys, check_value, make_config
from mimic_envs.envs.core import MimicCore
from mimic_envs.envs.imitation_env import _resolve_reference
from mimic_envs.envs.observations import ObservationAssembler
from mimic_envs.references import Reference
from reference_gen.eureka.env_observations import EurekaObservation, command_of
from reference_gen.eureka.env_view import StepViewBuilder
from reference_gen.eureka.human_rewards import human_reward, human_reward_skills
from reference_gen.eureka.registered import registered_reward
from reference_gen.eureka.reward_program import RewardProgramError
from reference_gen.eureka.reward_runner import repeat_problem
from reference_gen.eureka.step_reward import IsolatedRewardRunner
from reference_gen.eureka.step_view import sample_view

__all__ = ["EUREKA_DEFAULTS", "EurekaCore", "build_eureka_core", "resolve_reward"]

EUREKA_DEFAULTS: dict[str, Any] = {
    "termination__max_root_pos_error": None,
    "termination__max_root_rot_error": None,
    "reference__init_phase": "zero",
}
"""Where the Eureka envs' config differs from the Mimic envs' defaults (see the module doc)."""


def resolve_reward(robot: str, skill: str, reward: str | Path | None) -> tuple[str, str]:
    """The reward program's source and where it came from.

    ``reward`` is a path to a ``.py`` file (a :class:`~pathlib.Path`, or a one-line string
    ending in ``.py``), or the program's source itself. ``None`` picks the program registered
    for the robot and skill by a reward search
    (:func:`~reference_gen.eureka.registered.registered_reward`), else the skill's
    hand-written reward (:func:`~reference_gen.eureka.human_rewards.human_reward`).

    Returns:
        ``(source, origin)``, origin one of ``"given"``, ``"file <path>"``,
        ``"registered <path>"``, ``"hand-written"``.

    Raises:
        ValueError: the file is missing or unreadable, or there is no program for the skill.
    """
    if reward is None:
        path = registered_reward(robot, skill)
        if path is not None:
            return path.read_text(encoding="utf-8"), f"registered {path}"
        if skill in human_reward_skills(robot):
            return human_reward(robot, skill), "hand-written"
        raise ValueError(
            f"no reward program for {robot} {skill}: pass reward=PATH_OR_SOURCE, or register "
            "one with a reward search (mimic eureka); hand-written rewards exist for "
            + ", ".join(human_reward_skills(robot))
        )
    if isinstance(reward, Path) or (
        isinstance(reward, str) and "\n" not in reward and reward.strip().endswith(".py")
    ):
        path = Path(reward).expanduser()
        try:
            return path.read_text(encoding="utf-8"), f"file {path}"
        except (OSError, UnicodeDecodeError) as exc:
            raise ValueError(f"cannot read the reward program {path}: {exc}") from None
    if not isinstance(reward, str):
        raise ValueError(
            f"reward must be a path to a .py file or the program's source, got "
            f"{type(reward).__name__}"
        )
    if "\n" not in reward and "compute_reward" not in reward:  # a name, not a program
        raise ValueError(
            f"reward={reward!r} is neither a program (no compute_reward) nor a .py file; pass "
            "the path of a .py file or the program's source"
        )
    return reward, "given"


def _dry_run(runner: IsolatedRewardRunner, spec: robots.RobotSpec) -> list[str]:
    """Call the program on sample views of 4 robots, of 1, and of the 4 again (bitwise the
    same outputs: no state kept between calls, no uninitialised memory); its component names.
    ``validate_reward_program`` checks more (a second child); this costs no new child."""
    names: list[str] | None = None
    first = None
    for n, seed in ((4, 0), (1, 1)):
        try:
            out = runner(sample_view(spec, n, seed=seed))
        except RewardProgramError as exc:
            if n == 1:
                exc.message += " (with N = 1 robot)"
            raise
        comps = out[1]
        if names is not None and list(comps) != names:
            raise RewardProgramError(
                "shape",
                f"the components changed between calls ({names} then {list(comps)}); return "
                "the same component names every time",
            )
        names = list(comps)
        first = out if first is None else first
    assert names is not None and first is not None
    problem = repeat_problem(first, runner(sample_view(spec, 4, seed=0)), "on its third call")
    if problem is not None:
        raise problem
    return names


class EurekaCore(MimicCore):
    """N robots of one skill rewarded by a reward program (see the module docstring).

    Args:
        reference: the skill's reference (start state, clock, command, episode end).
        config: the env configuration (leg / wheel feed-forward of the reference is refused:
            it would hand the policy the reference).
        num_envs: N.
        num_threads: physics threads.
        reward_source: the reward program.
        reward_origin: where it came from (for ``env.reward_origin``).
        unsafe_no_isolation: serve the program where seccomp is unavailable.

    Raises:
        RewardProgramError: the program fails the static check or the dry run on sample step
            views (N = 4 and N = 1); nothing of it ran in this process.
    """

    def __init__(
        self,
        reference: Reference,
        config: MimicEnvConfig,
        num_envs: int,
        num_threads: int | None,
        reward_source: str,
        reward_origin: str = "given",
        unsafe_no_isolation: bool = False,
    ) -> None:
        c = config.control
        if c.reference_feedforward or c.wheel_feedforward:
            raise ValueError(
                "the Eureka envs take no reference feed-forward (control__reference_feedforward"
                " / control__wheel_feedforward): their policies never see the reference"
            )
        spec = robots.load(reference.robot)
        runner = IsolatedRewardRunner(
            reward_source, spec.num_wheels, unsafe_no_isolation=unsafe_no_isolation
        )
        try:
            self.component_names = _dry_run(runner, spec)
            super().__init__(reference, config, num_envs, num_threads)
        except BaseException:
            runner.close()
            raise
        self.runner = runner
        self.reward_source = reward_source
        self.reward_origin = reward_origin
        self.command = command_of(self.track)
        self.observation = EurekaObservation(
            12 + spec.num_wheels, config.observation.history_length, self.command is not None
        )
        self.layouts = self.observation.layouts
        self.assembler = ObservationAssembler(self.layouts, config.observation.mode, num_envs)
        self._noise = self.observation.noise_scales(config.noise)
        self.views = StepViewBuilder(spec, num_envs)
        self.last_arrays: dict[str, np.ndarray] | None = None
        """The step-view arrays of the last step (all N robots, before any reset)."""

    def evaluate_reward(
        self, s: BatchState, diverged: np.ndarray
    ) -> tuple[Any, dict[str, Any], dict[str, Any]]:
        """The program's reward and components (one call for all N robots); tracking errors."""
        _, _, errors = rewards.evaluate(s, self.params, self.reward_context)
        arrays = self.views.arrays(s, self.steps * self.dt, self.track.phase[self.index], diverged)
        self.last_arrays = arrays
        reward, components = self.runner.call_arrays(arrays, self.dt, self.num_envs)
        if list(components) != self.component_names:
            raise RewardProgramError(
                "shape",
                f"the components changed between calls ({self.component_names} then "
                f"{list(components)}); return the same component names every time",
            )
        return reward, components, errors

    def observation_pool(self, s: BatchState, rows: Any) -> Any:
        """Proprio, task and privileged channels of robots ``rows`` (no reference channels)."""
        index = self.index[rows]
        return self.observation.pool(
            s, self.track.phase_features[index], self.steps[rows] * self.dt, self.command
        )

    def close(self) -> None:
        """Stop the reward program's child and the physics threads."""
        self.runner.close()
        super().close()


EUREKA_KEYWORDS: tuple[str, ...] = (
    "reward", "obs_mode", "randomize", "reference", "robot", "skill", "render_mode", "config",
    "num_threads", "num_envs", "autoreset_mode", "unsafe_no_isolation",
)  # fmt: skip
"""The Eureka envs' own keyword arguments (an unknown one's error suggests the closest)."""


def build_eureka_core(
    robot: str | None,
    skill: str | None,
    reference: Reference | str | Path | None,
    reward: str | Path | None,
    obs_mode: str | None,
    randomize: bool | None,
    config: MimicEnvConfig | dict[str, Any] | None,
    overrides: dict[str, Any],
    num_envs: int,
    num_threads: int | None,
    unsafe_no_isolation: bool = False,
) -> EurekaCore:
    """The core for the constructor arguments shared by ``EurekaEnv`` and ``EurekaVecEnv``.

    :data:`EUREKA_DEFAULTS` apply unless ``config`` is a full :class:`MimicEnvConfig` (then
    it is taken as it is) or ``overrides`` set the same keys.
    """
    target = f"Eureka{robots.load(robot).env_name}-{skill}-v0" if robot and skill else None
    check_keys(overrides, EUREKA_KEYWORDS, target)
    _refuse_reward_keys(config, overrides)
    if isinstance(config, MimicEnvConfig):
        cfg = make_config(config, **overrides)
    else:
        # a nested dict is overrides in group={field: value} form, over the Eureka defaults
        cfg = make_config(make_config(None, **EUREKA_DEFAULTS), **{**(config or {}), **overrides})
    if obs_mode is not None:
        cfg = make_config(cfg, observation__mode=obs_mode)
    if randomize is not None:  # checked as a bool: "False" or 0 is no way to say False
        randomize = check_value("randomize", "randomization__enabled", randomize)
        cfg = make_config(cfg, randomization__enabled=randomize)
    ref = _resolve_reference(robot, skill, reference)
    source, origin = resolve_reward(ref.robot, skill or ref.skill, reward)
    try:
        return EurekaCore(
            ref, cfg, num_envs, num_threads, source, origin,
            unsafe_no_isolation=unsafe_no_isolation,
        )  # fmt: skip
    except RewardProgramError as exc:
        where = _origin_note(origin)
        if where:
            exc.message += where
        raise


def _origin_note(origin: str) -> str:
    """Where a failing program came from, when it is a file (a registered one or ``reward=``
    a path): the message of its error names the file."""
    kind, _, path = origin.partition(" ")
    if kind == "registered":
        return (
            f" (in the reward program registered at {path}: fix or delete that file, or pass "
            "reward=PATH_OR_SOURCE)"
        )
    if kind == "file":
        return f" (in {path})"
    return ""


def _refuse_reward_keys(
    config: MimicEnvConfig | dict[str, Any] | None, overrides: dict[str, Any]
) -> None:
    """The Mimic envs' imitation-reward settings do nothing here: refuse them, in one line.

    Raises:
        ValueError: a ``reward__*`` override or a ``reward`` group in a ``config`` dict.
    """
    keys = [k for k in overrides if k.startswith("reward__")]
    if isinstance(config, dict):
        keys += [f"config[{k!r}]" for k in config if k == "reward" or k.startswith("reward__")]
    if keys:
        raise ValueError(
            f"{', '.join(keys)}: the Eureka envs' reward is the reward program (reward=); the "
            "Mimic envs' imitation-reward settings (reward__*) have no effect here"
        )
