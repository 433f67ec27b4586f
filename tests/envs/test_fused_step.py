"""The fused evaluation equals the term and channel functions of the tables (the truth)."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import mimic_envs  # noqa: F401
from mimic_envs import robots
from mimic_envs.envs import rewards
from mimic_envs.envs.batch_state import BatchState, field_shapes, random_state
from mimic_envs.envs.body_kinematics import LegPointMap, leg_points
from mimic_envs.envs.observations import compute_pool

IDS = ("MimicGo2-Trot-v0", "MimicGo2W-FrontFlip-v0")
TOL = {"rtol": 1e-12, "atol": 1e-12}


def _vec(env_id: str, n: int, **kwargs):
    return gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)


def _random_state(core, rng: np.random.Generator) -> BatchState:
    """A batch state of the core's N robots with every field random."""
    probe = core.state(slice(None), core.last_action)
    return random_state(field_shapes(probe), core.num_envs, rng)


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("mode", ["teacher", "student", "dict"])
def test_fused_path_equals_the_term_and_channel_functions(env_id, mode):
    rng = np.random.default_rng(0)
    for n in (1, 7):
        venv = _vec(env_id, n, obs_mode=mode, randomize=True)
        core = venv.unwrapped.core
        for _ in range(5):
            s = _random_state(core, rng)
            flat_s = core.flat_state.load(s)
            reward, terms, errors = rewards.evaluate(s, core.params, core.reward_context)
            f_reward, f_terms, f_errors = core.evaluate_reward(flat_s, None)
            np.testing.assert_allclose(f_reward, reward, **TOL)
            assert list(f_terms) == list(rewards.TERM_NAMES) == list(terms)
            for t in rewards.TERMS:
                raw, w = t.fn(s, core.reward_context), core.params.weights[t.name]
                value = (
                    w * np.exp(-core.params.scales[t.name] * raw) if t.kind == "reward" else w * raw
                )
                np.testing.assert_allclose(f_terms[t.name], value, **TOL, err_msg=t.name)
            assert list(f_errors) == list(rewards.TRACKING_ERRORS)
            for k in rewards.TRACKING_ERRORS:
                np.testing.assert_allclose(f_errors[k], errors[k], **TOL, err_msg=k)
            np.testing.assert_allclose(
                core.observation_pool(flat_s, slice(None)), compute_pool(s, core.layouts), **TOL
            )
        venv.close()


@pytest.mark.parametrize("env_id", IDS)
def test_flat_state_fill_equals_the_core_state(env_id):
    """The preallocated state fill computes every BatchState field as ``MimicCore.state``."""
    venv = _vec(env_id, 3, randomize=True)
    core = venv.unwrapped.core
    venv.reset(seed=2)
    rng = np.random.default_rng(1)
    for _ in range(40):
        venv.step(rng.uniform(-1, 1, venv.action_space.shape))
        a = rng.uniform(-1, 1, core.last_action.shape)
        fused, plain = core.flat_state.fill(a), core.state(slice(None), a)
        for f in dataclasses.fields(BatchState):
            if f.name != "xp":
                np.testing.assert_allclose(getattr(fused, f.name), getattr(plain, f.name),
                                           rtol=0, atol=1e-14, err_msg=f.name)  # fmt: skip
    venv.close()


@pytest.mark.parametrize("robot", ["go2", "go2w"])
def test_leg_point_map_equals_leg_points(robot):
    spec = robots.load(robot)
    q = np.random.default_rng(0).uniform(-3, 3, (50, spec.num_joints))
    np.testing.assert_allclose(
        LegPointMap(spec)(q).reshape(50, -1, 3), leg_points(spec, q), rtol=0, atol=1e-15
    )


def test_the_generic_path_is_used_for_other_array_modules(monkeypatch):
    """A backend whose arrays are not numpy gets the term-by-term (array-API) path."""
    calls = []

    class Namespace:  # numpy under another name: what a torch namespace is to the core
        def __getattr__(self, name):
            calls.append(name)
            return getattr(np, name)

    fused = gym.make("MimicGo2-Trot-v0", randomize=True)
    monkeypatch.setattr("mimic_envs.envs.core.array_namespace", lambda x: Namespace())
    generic = gym.make("MimicGo2-Trot-v0", randomize=True)
    assert generic.unwrapped.core.flat_state is None
    assert fused.unwrapped.core.flat_state is not None
    for env in (fused, generic):
        env.reset(seed=4)
    rng = np.random.default_rng(0)
    for _ in range(20):
        a = rng.uniform(-0.5, 0.5, fused.action_space.shape)
        (o1, r1, *_), (o2, r2, *_) = fused.step(a), generic.step(a)
        np.testing.assert_allclose(o1, o2, rtol=0, atol=1e-6)
        assert r1 == pytest.approx(r2, abs=1e-9)
    assert "exp" in calls and "concat" in calls  # the term and channel functions ran
    fused.close()
    generic.close()
