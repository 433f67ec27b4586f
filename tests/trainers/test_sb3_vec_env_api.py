"""`MimicSB3VecEnv` keeps SB3's ``VecEnv`` contract: indices, seeds, options, reset infos."""

from __future__ import annotations

from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

import mimic_envs  # noqa: F401
from mimic_envs.trainers.sb3_vec_env import MimicSB3VecEnv

ENV_ID = "MimicGo2-Custom-v0"


@pytest.fixture
def venv(reference_path):
    v = MimicSB3VecEnv(gym.make_vec(ENV_ID, num_envs=3, reference=str(reference_path)))
    yield v
    v.close()


def _phases(v: MimicSB3VecEnv) -> np.ndarray:
    core = v.venv.core
    return np.asarray(core.track.phase[core.index])


@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda v: v.env_method("reset", indices=[0]), "env_method('reset', indices=[0])"),
        (lambda v: v.set_attr("foo", 1, indices=[1]), "set_attr('foo', ..., indices=[1])"),
        (lambda v: v.get_attr("num_envs", indices=2), "get_attr('num_envs', indices=2)"),
    ],
)
def test_a_strict_subset_of_indices_is_refused(venv, call, name):
    with pytest.raises(NotImplementedError, match="one batched env") as err:
        call(venv)
    assert name in str(err.value) and "call it without indices" in str(err.value)
    assert not hasattr(venv.venv, "foo")


def test_all_indices_act_on_the_batched_env(venv):
    assert venv.get_attr("num_envs") == [3, 3, 3]
    assert venv.get_attr("num_envs", indices=[2, 0, 1]) == [3, 3, 3]
    venv.set_attr("foo", 7, indices=range(3))
    assert venv.venv.foo == 7
    results = venv.env_method("reset", indices=None, seed=0)
    assert len(results) == 3 and results[0][0].shape == (3, *venv.observation_space.shape)
    assert (
        venv.get_attr("num_envs", indices=[]) == [] and venv.env_method("reset", indices=[]) == []
    )


def test_set_options_reaches_the_next_reset_only(venv):
    venv.seed(0)
    venv.set_options({"phase": 0.0})
    venv.reset()
    assert np.all(_phases(venv) == 0.0)
    assert [info["phase"] for info in venv.reset_infos] == [0.0, 0.0, 0.0]
    assert venv._options == [{}, {}, {}]  # used once, as in SB3's DummyVecEnv
    venv.set_options({"phase": 0.5})
    venv.reset()
    assert np.allclose(_phases(venv), 0.5)


def test_differing_per_robot_options_are_refused(venv):
    venv.set_options([{"phase": 0.0}, {"phase": 0.5}, {"phase": 0.0}])
    with pytest.raises(ValueError, match="same for every robot"):
        venv.reset()


def test_reset_infos_hold_each_robots_row_of_the_reset_info(venv):
    venv.reset()
    info = venv.last_info
    assert len(venv.reset_infos) == 3
    for i, robot in enumerate(venv.reset_infos):
        assert set(robot) == {"phase", "cycle", "reference_index", "dr_params"}
        assert robot["phase"] == info["phase"][i] and robot["cycle"] == info["cycle"][i]
        assert robot["reference_index"] == info["reference_index"][i]
        np.testing.assert_array_equal(robot["dr_params"], info["dr_params"][i])


def _rollout(v: MimicSB3VecEnv, seed: int | None) -> np.ndarray:
    seeds = list(v.seed(seed))
    assert seeds == [seeds[0] + i for i in range(v.num_envs)]
    obs = [v.reset()]
    rng = np.random.default_rng(0)
    for _ in range(3):
        obs.append(v.step(rng.uniform(-0.3, 0.3, (v.num_envs, 12)))[0])
    return np.stack(obs)


def test_seed_then_reset_is_reproducible_and_seeds_robot_i_with_s_plus_i(venv, reference_path):
    assert list(venv.seed(5)) == [5, 6, 7]
    first = _rollout(venv, 5)
    np.testing.assert_array_equal(_rollout(venv, 5), first)
    single = gym.make(ENV_ID, reference=str(reference_path))
    obs0, _ = single.reset(seed=6)  # robot 1 of seed 5
    np.testing.assert_allclose(first[0][1], obs0, atol=1e-12)
    single.close()
    # seed(None) draws a seed (SB3's base class), so two unseeded rollouts differ
    assert None not in venv.seed(None)
    assert not np.array_equal(_rollout(venv, None), _rollout(venv, None))


def test_a_batched_env_without_same_step_autoreset_is_refused():
    stand_in = SimpleNamespace(autoreset_mode=AutoresetMode.NEXT_STEP, num_envs=2)
    with pytest.raises(ValueError, match=r"needs autoreset_mode SAME_STEP .* got .*NEXT_STEP"):
        MimicSB3VecEnv(stand_in)
