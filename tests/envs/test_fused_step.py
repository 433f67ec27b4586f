"""The fused evaluation equals the term and channel functions of the tables (the truth)."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import mimic_envs  # noqa: F401
from mimic_envs.envs import rewards
from mimic_envs.envs.batch_state import BatchState
from mimic_envs.envs.observations import compute_pool

IDS = ("MimicGo2-Trot-v0", "MimicGo2W-FrontFlip-v0")
TOL = {"rtol": 1e-12, "atol": 1e-12}


def _random_state(core, rng: np.random.Generator, n: int) -> BatchState:
    """A batch state with every field random (shapes of the robot's own state)."""
    probe = core.state(slice(None), core.last_action)
    fields = {}
    for f in dataclasses.fields(BatchState):
        if f.name == "xp":
            continue
        x = np.asarray(getattr(probe, f.name))
        shape = (n, *x.shape[1:])
        if x.dtype == bool:
            fields[f.name] = rng.random(shape) < 0.5
        else:
            fields[f.name] = rng.normal(size=shape) * rng.choice([0.01, 1.0, 30.0])
    q = fields["root_quat"]
    fields["root_quat"] = q / np.linalg.norm(q, axis=1, keepdims=True)
    fields["contacts"] = (fields["contacts"] > 0).astype(float)
    return BatchState(**fields, xp=np)


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("mode", ["teacher", "student", "dict"])
def test_fused_path_equals_the_term_and_channel_functions(env_id, mode):
    env = gym.make(env_id, obs_mode=mode, randomize=True)
    core = env.unwrapped.core
    rng = np.random.default_rng(0)
    for n in (1, 7):
        for _ in range(5):
            s = _random_state(core, rng, n)
            reward, terms, errors = rewards.evaluate(s, core.params, core.reward_context)
            f_reward, f_terms, f_errors = core.evaluate(s)
            np.testing.assert_allclose(f_reward, reward, **TOL)
            assert list(f_terms) == list(rewards.TERM_NAMES) == list(terms)
            for k, t in zip(rewards.TERMS, f_terms, strict=True):
                np.testing.assert_allclose(f_terms[k.name], terms[k.name], **TOL, err_msg=t)
                raw = t_raw = k.fn(s, core.reward_context)
                if k.kind == "reward":
                    t_raw = np.exp(-core.params.scales[k.name] * raw) * core.params.weights[k.name]
                else:
                    t_raw = raw * core.params.weights[k.name]
                np.testing.assert_allclose(f_terms[k.name], t_raw, **TOL, err_msg=k.name)
            assert list(f_errors) == list(rewards.TRACKING_ERRORS)
            for k in rewards.TRACKING_ERRORS:
                np.testing.assert_allclose(f_errors[k], errors[k], **TOL, err_msg=k)
            np.testing.assert_allclose(core.pool(s), compute_pool(s, core.layouts), **TOL)
    env.close()


def test_the_generic_path_is_used_for_other_array_modules(monkeypatch):
    """A state whose ``xp`` is not numpy is evaluated term by term (the array-API path)."""
    env = gym.make("MimicGo2-Trot-v0")
    env.reset(seed=0)
    core = env.unwrapped.core
    s = core.state(slice(None), core.last_action)
    calls = []

    class Namespace:  # numpy under another name: what a torch namespace is to the core
        def __getattr__(self, name):
            calls.append(name)
            return getattr(np, name)

    other = dataclasses.replace(s, xp=Namespace())
    reward, terms, errors = core.evaluate(other)
    pool = core.pool(other)
    assert "exp" in calls and "concat" in calls  # the term and channel functions ran
    f_reward, _, _ = core.evaluate(s)
    np.testing.assert_allclose(reward, f_reward, **TOL)
    np.testing.assert_allclose(pool, core.pool(s), **TOL)
    env.close()
