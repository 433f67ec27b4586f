"""Rollouts of MimicAgent policies for the task fitness F: the Mimic env with step views.

The MimicAgent-vs-Eureka comparison scores both methods' final policies with the same F over
the same kind of rollout: from the reference's first frame, ending only on a fall, a
divergence or the episode's time limit. The Mimic env's terminations on deviation from the
reference (``termination__max_root_pos_error`` / ``max_root_rot_error``) are therefore off in
:func:`mimic_policy_rollout`, as they are in the ``Eureka…`` envs: left on, they would end a
MimicAgent episode early and F (a speed is displacement over the rollout's duration) would be
measured over a different horizon than Eureka's. :class:`MimicStepViews` wraps a batched Mimic env
(``gym.make_vec("MimicGo2W-FrontFlip-v0", ...)``) so that, like an ``Eureka…`` env, it shows
after every step the :class:`~reference_gen.eureka.step_view.StepView` of the state the step
ended in (before any autoreset): it listens on the core's documented reward hook
(``evaluate_reward(s, diverged)``) and builds the view there with the Eureka envs' own
:class:`~reference_gen.eureka.env_view.StepViewBuilder`. :func:`mimic_policy_rollout` runs a
policy on it with :func:`~reference_gen.eureka.policy_rollout.policy_rollout`.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from reference_gen.eureka.env_core import EUREKA_DEFAULTS
from reference_gen.eureka.env_view import StepViewBuilder
from reference_gen.eureka.policy_rollout import policy_rollout
from reference_gen.eureka.rollout import Rollout
from reference_gen.eureka.step_view import StepView

__all__ = ["ROLLOUT_DEFAULTS", "MimicStepViews", "mimic_policy_rollout"]


class MimicStepViews(gym.vector.VectorWrapper):
    """A batched Mimic env that also exposes :meth:`step_view` (see the module docstring)."""

    def __init__(self, env: gym.vector.VectorEnv) -> None:
        super().__init__(env)
        core = env.unwrapped.core
        builder = StepViewBuilder(core.spec, env.num_envs)
        reward_hook = core.evaluate_reward
        self._arrays: dict[str, Any] | None = None

        def evaluate_reward(s: Any, diverged: Any) -> Any:
            out = reward_hook(s, diverged)
            phase = core.track.phase[core.index]
            self._arrays = builder.arrays(s, core.steps * core.dt, phase, diverged)
            return out

        core.evaluate_reward = evaluate_reward
        self._dt = float(core.dt)

    def step_view(self) -> StepView:
        """The step view of the last step (all N robots, before any autoreset)."""
        if self._arrays is None:
            raise RuntimeError("no step yet: call step() first")
        return StepViewBuilder.view(self._arrays, self._dt)


ROLLOUT_DEFAULTS: dict[str, Any] = {**EUREKA_DEFAULTS, "num_threads": 1}
"""The Mimic env settings of a scoring rollout: the ``Eureka…`` envs' own settings
(:data:`~reference_gen.eureka.env_core.EUREKA_DEFAULTS`: from the reference's first frame, no
termination on deviation from it), so that both methods' policies are scored on the same
episode rules, and one physics thread."""


def mimic_policy_rollout(
    policy: Any, env_id: str, *, robots: int = 4, seed: int = 0, **env_kwargs: Any
) -> Rollout:
    """Roll ``policy`` out on ``robots`` robots of the Mimic env ``env_id``, one episode each,
    with the ``Eureka…`` envs' episode rules (:data:`ROLLOUT_DEFAULTS`): from the reference's
    first frame, no termination on deviation from the reference. ``env_kwargs`` override them.
    """
    import mimic_envs  # noqa: F401  (registers the ids)

    kwargs = {**ROLLOUT_DEFAULTS, **env_kwargs}
    if getattr(policy, "obs_mode", None):
        kwargs.setdefault("obs_mode", policy.obs_mode)
    venv = gym.make_vec(env_id, num_envs=robots, vectorization_mode="vector_entry_point", **kwargs)
    env = MimicStepViews(venv)
    core = venv.unwrapped.core
    try:
        return policy_rollout(
            policy, env, robot=core.spec.name, skill=core.reference.skill, seed=seed
        )
    finally:
        env.close()
