"""A tiny batched stand-in for an ``Eureka…`` env, for trainer tests that need no physics.

N point robots glide along x at the velocity the first action entry asks for (1 m/s at +1);
an episode lasts 25 control steps. It follows the Eureka env contract the trainer relies on:
``reward=SOURCE`` (a reward program, run in-process: tests only run their own programs),
``info["reward_terms"]`` = the components as (N,) arrays, ``info["step_view"]`` = the step
view, a program failing during a step raising ``RewardProgramError`` from ``step()``, and
SAME_STEP autoreset.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode

from mimic_envs import robots
from reference_gen.eureka.replay import standing_still
from reference_gen.eureka.reward_program import RewardProgramError
from reference_gen.eureka.step_view import StepView

FAKE_ID = "FakeEurekaGo2-Trot-v0"
EPISODE_STEPS = 25


class FakeEurekaVecEnv(gym.vector.VectorEnv):
    metadata: ClassVar[dict[str, Any]] = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int = 1, reward: str = "", **_: Any):
        self.num_envs = n = num_envs
        self.single_observation_space = gym.spaces.Box(-np.inf, np.inf, (3,), np.float32)
        self.single_action_space = gym.spaces.Box(-1.0, 1.0, (12,), np.float32)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, n)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, n)
        scope: dict[str, Any] = {}
        exec(compile(reward, "<reward>", "exec"), scope)  # trusted: the tests' own programs
        self._reward = scope["compute_reward"]
        self._template = standing_still(robots.load("go2"), 1).step(0)
        self._x = np.zeros(n)
        self._v = np.zeros(n)
        self._t = np.zeros(n, dtype=int)
        self.calls = 0
        self.step_view: StepView | None = None

    def _obs(self) -> np.ndarray:
        return np.stack([self._x, self._v, self._t / EPISODE_STEPS], axis=1).astype(np.float32)

    def _view(self, action: np.ndarray) -> StepView:
        n, tpl = self.num_envs, self._template

        def rows(a: np.ndarray) -> np.ndarray:
            return np.repeat(np.asarray(a)[:1], n, axis=0)

        fields = {f.name: rows(getattr(tpl, f.name)) for f in dataclasses.fields(StepView)
                  if f.name != "dt"}  # fmt: skip
        pos, vel = fields["base_pos"].copy(), np.zeros((n, 3))
        pos[:, 0] = self._x
        vel[:, 0] = self._v
        fields |= {"base_pos": pos, "base_lin_vel": vel, "base_lin_vel_b": vel,
                   "action": action, "prev_action": action,
                   "time": self._t * 0.02, "phase": (self._t / EPISODE_STEPS) % 1.0}  # fmt: skip
        fields["ee_pos"] = fields["ee_pos"] + pos[:, None, :] - rows(tpl.base_pos)[:, None, :]
        return StepView(**fields, dt=0.02)

    def reset(self, *, seed: Any = None, options: Any = None) -> tuple[np.ndarray, dict]:
        self._x[:], self._v[:], self._t[:] = 0.0, 0.0, 0
        return self._obs(), {}

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        a = np.clip(np.asarray(actions, dtype=float), -1, 1)
        self._v = a[:, 0].copy()
        self._x = self._x + self._v * 0.02
        self._t += 1
        self.calls += 1
        view = self._view(a)
        try:
            reward, components = self._reward(view)
        except Exception as exc:
            msg = f"{type(exc).__name__}: {exc}"
            raise RewardProgramError("runtime", msg, step=self.calls) from None
        reward = np.asarray(reward, dtype=float)
        if not np.all(np.isfinite(reward)):
            raise RewardProgramError("non_finite", "the reward is NaN or inf", step=self.calls)
        self.step_view = view
        truncated = self._t >= EPISODE_STEPS
        terminated = np.zeros(self.num_envs, dtype=bool)
        info: dict[str, Any] = {
            "reward_terms": {k: np.asarray(v, dtype=float) for k, v in components.items()},
            "step_view": view,
        }
        obs = self._obs()
        if truncated.any():
            info["final_obs"] = np.array([obs[i] if d else None for i, d in enumerate(truncated)],
                                         dtype=object)  # fmt: skip
            info["_final_obs"] = truncated.copy()
            info["termination_reason"] = np.where(truncated, "time_limit", "")
            self._x[truncated], self._v[truncated], self._t[truncated] = 0.0, 0.0, 0
            obs = self._obs()
        else:
            info["termination_reason"] = np.full(self.num_envs, "")
        return obs, reward, terminated, truncated, info


if FAKE_ID not in gym.registry:
    gym.register(id=FAKE_ID, entry_point=None, vector_entry_point=f"{__name__}:FakeEurekaVecEnv")
