"""The ``Eureka{Robot}-{Skill}-v0`` envs: a skill rewarded by a reward program, no reference.

``gym.make("EurekaGo2-Trot-v0")`` is :class:`EurekaEnv` and ``gym.make_vec(...,
num_envs=N, vectorization_mode="vector_entry_point")`` is :class:`EurekaVecEnv`; the single env
is the N = 1 case of the vector env's core (:class:`~reference_gen.eureka.env_core.EurekaCore`),
as ``MimicEnv`` is of ``MimicVecEnv``. The robot, physics, control, domain randomization and
terminations on falls and divergence are the Mimic envs'; the observation has no reference
(:mod:`reference_gen.eureka.env_observations`); the reward is a reward program
(:mod:`reference_gen.eureka.reward_program`) run every control step for all N robots in one
round trip to an isolated child (:mod:`reference_gen.eureka.step_reward`).

The ids are registered by ``import mimic_envs`` (one per registry reference, with string entry
points, so ``mimic_envs`` never imports ``reference_gen`` itself).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from gymnasium.vector import AutoresetMode

from mimic_envs.envs.config import MimicEnvConfig
from mimic_envs.envs.env_docstring import indent
from mimic_envs.envs.imitation_env import MimicEnv
from mimic_envs.envs.vector_env import (
    MimicVecEnv,
    check_autoreset_mode,
    check_num_envs,
    set_episode_steps,
)
from mimic_envs.references import Reference
from reference_gen.eureka import env_observations
from reference_gen.eureka.env_core import EurekaCore, build_eureka_core
from reference_gen.eureka.reward_program import RewardProgramError
from reference_gen.eureka.step_view import StepView

__all__ = ["EurekaEnv", "EurekaVecEnv"]

_DOC = r"""

    ## Reward
    ``reward=PATH_OR_SOURCE`` (a ``.py`` file or the program's text); by default the program
    a reward search registered for this robot and skill
    (:func:`reference_gen.eureka.registered.registered_reward`), else the skill's hand-written
    reward. ``env.unwrapped.reward_source`` / ``.reward_origin`` say which. The program defines
    ``compute_reward(s) -> (reward, components)`` over a read-only
    :class:`~reference_gen.eureka.step_view.StepView` ``s`` of N robots (``reward`` and every
    component of shape (N,), summing to the reward). It is checked before the env exists:
    the static check (imports, ``open`` / ``exec`` / ``eval`` / ``__import__``, dunder and
    private attributes, dynamic ``getattr`` ...), then a dry run on sample views of 4
    robots, of 1 and of the 4 again (bitwise the same outputs); a problem raises
    :class:`~reference_gen.eureka.reward_program.RewardProgramError` whose message is
    written as feedback for the LLM that wrote it. It runs in an isolated child process
    (seccomp, no files, no network, a dropped uid), never in the env's own process.
    ``info["reward_terms"]`` holds its components. A program that raises, times out or
    returns something non-finite or of the wrong shape at a step makes ``step()`` raise
    ``RewardProgramError`` naming the step (``err.step``: ``step()`` calls since the last
    ``reset()``, so the state's ``s.time`` is ``err.step * dt``) and the problem; reset or
    close the env after it. A robot whose simulation diverged gets reward and components 0.

    ## Observation
    No reference channels (Eureka's policies get no reference): proprioception, the skill clock
    (``task/phase``, ``task/time``) and, for skills with one, the command (``task/command``:
    target body-frame forward / left velocity and yaw rate, the reference's mean over a cycle);
    the privileged block without the reference lookahead. ``obs_mode`` ``"teacher"``
    (default), ``"student"`` (with a 50-frame proprio history) or ``"dict"``;
    ``env.unwrapped.obs_layout`` maps channels to slices.

    {table}

    ## Episodes
    As the Mimic envs (falls and divergence terminate; a one-off skill truncates at the end of
    its reference; ``termination__episode_length_s`` truncates), except: no termination on
    deviation from the reference, and episodes start from the reference's first frame
    (``reference__init_phase="zero"``; ``"random"`` restores reference-state
    initialization). Leg / wheel feed-forward of the reference is refused.
"""


class EurekaVecEnv(MimicVecEnv):
    """N robots of one skill rewarded by a reward program, stepped together.

    Robot i behaves like ``gym.make`` of the same id with seed ``seed + i``; autoreset is
    ``SAME_STEP`` by default or ``NEXT_STEP`` (``autoreset_mode``, as in ``MimicVecEnv``), and
    ``info["reward_terms"]`` holds (N,) arrays of the program's components.

    Args:
        robot, skill, reference: the skill (as ``MimicVecEnv``; the registered ids pass robot and
            skill).
        reward: the reward program (see "Reward"); ``None`` for the default.
        num_envs: N >= 1. num_threads: physics threads.
        max_episode_steps: episodes time out after this many control steps (as ``MimicVecEnv``).
        autoreset_mode: ``"SameStep"`` (default) or ``"NextStep"`` (as ``MimicVecEnv``).
        obs_mode, randomize, config, overrides: as ``MimicVecEnv``.
        unsafe_no_isolation: serve the program where seccomp is unavailable (not recommended).
    """

    core: EurekaCore
    shared_attributes: ClassVar[tuple[str, ...]] = (
        *MimicVecEnv.shared_attributes, "command", "reward_components", "reward_origin",
        "reward_source",
    )  # fmt: skip

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.SAME_STEP}  # noqa: RUF012

    def __init__(
        self,
        robot: str | None = None,
        skill: str | None = None,
        reference: Reference | str | Path | None = None,
        *,
        reward: str | Path | None = None,
        num_envs: int = 1,
        autoreset_mode: AutoresetMode | str = AutoresetMode.SAME_STEP,
        num_threads: int | None = None,
        max_episode_steps: int | None = None,
        obs_mode: str | None = None,
        render_mode: str | None = None,
        randomize: bool | None = None,
        config: MimicEnvConfig | dict[str, Any] | None = None,
        unsafe_no_isolation: bool = False,
        **overrides: Any,
    ) -> None:
        n = check_num_envs(num_envs)
        mode = check_autoreset_mode(autoreset_mode)
        if render_mode is not None:
            raise ValueError(
                "EurekaVecEnv does not render; render one robot with gym.make(..., "
                "render_mode='rgb_array')"
            )
        core = build_eureka_core(
            robot, skill, reference, reward, obs_mode, randomize, config, overrides, n,
            num_threads, unsafe_no_isolation,
        )  # fmt: skip
        if max_episode_steps is not None and max_episode_steps != -1:  # -1: no limit of its own
            set_episode_steps(core, max_episode_steps, config, overrides)
        self.attach(core, mode)
        self.steps_since_reset = 0
        """``step()`` calls since the last ``reset()`` (what a RewardProgramError's step names)."""

    @property
    def reward_source(self) -> str:
        """The reward program's source."""
        return self.core.reward_source

    @property
    def reward_origin(self) -> str:
        """Where the program came from: ``"given"``, ``"file …"``, ``"registered …"`` or
        ``"hand-written"``."""
        return self.core.reward_origin

    @property
    def reward_components(self) -> list[str]:
        """The program's component names, in order."""
        return list(self.core.component_names)

    @property
    def command(self) -> np.ndarray | None:
        """The skill's command (forward m/s, left m/s, yaw rate rad/s), or None."""
        return None if self.core.command is None else self.core.command.copy()

    def step_view(self) -> StepView:
        """The step view of the last step, as the program saw it (before any autoreset)."""
        if self.core.last_arrays is None:
            raise RuntimeError("no step yet: call step() first")
        return self.core.views.view(self.core.last_arrays, self.core.dt)

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset every robot (robot i seeded with ``seed + i``)."""
        self.steps_since_reset = 0
        return super().reset(seed=seed, options=options)

    def _reset_info(self) -> dict[str, Any]:
        info = super()._reset_info()
        nan = np.full(self.num_envs, np.nan)
        info["reward_terms"] = {k: nan.copy() for k in self.core.component_names}
        return info

    def step(self, actions: Any) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every robot; raises :class:`RewardProgramError` (naming the step) if the
        reward program fails."""
        self.steps_since_reset += 1
        try:
            return super().step(actions)
        except RewardProgramError as exc:
            raise exc.at_step(self.steps_since_reset) from None


class EurekaEnv(MimicEnv):
    """One robot of a skill rewarded by a reward program (the N = 1 case of EurekaVecEnv).

    Args:
        robot, skill, reference: the skill (the registered ids pass robot and skill).
        reward: the reward program (see "Reward"); ``None`` for the default.
        obs_mode, render_mode, randomize, config, overrides: as ``MimicEnv``.
        unsafe_no_isolation: serve the program where seccomp is unavailable (not recommended).
    """

    core: EurekaCore

    def __init__(
        self,
        robot: str | None = None,
        skill: str | None = None,
        reference: Reference | str | Path | None = None,
        *,
        reward: str | Path | None = None,
        obs_mode: str | None = None,
        render_mode: str | None = None,
        randomize: bool | None = None,
        config: MimicEnvConfig | dict[str, Any] | None = None,
        unsafe_no_isolation: bool = False,
        **overrides: Any,
    ) -> None:
        self.check_render_mode(render_mode)
        num_threads = overrides.pop("num_threads", 1)
        core = build_eureka_core(
            robot, skill, reference, reward, obs_mode, randomize, config, overrides, 1,
            num_threads, unsafe_no_isolation,
        )  # fmt: skip
        self.attach(core, render_mode)
        self.steps_since_reset = 0
        """``step()`` calls since the last ``reset()`` (what a RewardProgramError's step names)."""

    reward_source = EurekaVecEnv.reward_source
    reward_origin = EurekaVecEnv.reward_origin
    reward_components = EurekaVecEnv.reward_components
    command = EurekaVecEnv.command
    step_view = EurekaVecEnv.step_view

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the robot (to the reference's first frame by default)."""
        self.steps_since_reset = 0
        return super().reset(seed=seed, options=options)

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """One 50 Hz step; raises :class:`RewardProgramError` (naming the step) if the reward
        program fails."""
        self.steps_since_reset += 1
        try:
            return super().step(action)
        except RewardProgramError as exc:
            raise exc.at_step(self.steps_since_reset) from None

    def playback_step(self) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """One step with the robot set to the reference kinematically, scored by the program."""
        self.steps_since_reset += 1
        try:
            return super().playback_step()
        except RewardProgramError as exc:
            raise exc.at_step(self.steps_since_reset) from None


_SECTIONS = _DOC.replace("{table}", indent(env_observations.markdown_table()))
EurekaEnv.__doc__ = (EurekaEnv.__doc__ or "") + _SECTIONS
EurekaVecEnv.__doc__ = (EurekaVecEnv.__doc__ or "") + _SECTIONS
