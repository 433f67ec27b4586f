"""Gymnasium conventions: episode limits, model edits, honest ids, vector-env attributes,
keyword suggestions and vector seeds, each as Gymnasium's own envs and vector envs have them."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

import mimic_envs  # noqa: F401  (registers the ids)
from mimic_envs.envs.config import UnknownConfigKeyError

ENV_ID = "MimicGo2-Trot-v0"


def _steps_to_end(env, limit: int) -> tuple[int, bool, bool, object]:
    """Zero-action steps until the episode ends (at most ``limit``): (steps, terminated,
    truncated, termination reason of the last step)."""
    zero = np.zeros(env.action_space.shape)
    steps = 0
    while steps < limit:
        _, _, terminated, truncated, info = env.step(zero)
        steps += 1
        if terminated or truncated:
            break
    return steps, terminated, truncated, info["termination_reason"]


# ------------------------------------------------------------------- max_episode_steps
def test_make_vec_takes_max_episode_steps_as_its_time_limit():
    venv = gym.make_vec(ENV_ID, num_envs=2, max_episode_steps=12)
    assert venv.config.termination.episode_length_s == pytest.approx(12 * venv.dt)
    assert venv.spec.kwargs["max_episode_steps"] == 12
    venv.reset(seed=0)
    zero = np.zeros((2, 12))
    for _ in range(11):
        *_, terminated, truncated, _ = venv.step(zero)
        assert not (terminated | truncated).any()
    *_, terminated, truncated, info = venv.step(zero)
    assert truncated.all() and not terminated.any()
    assert list(info["termination_reason"]) == ["timeout", "timeout"]
    venv.close()


def test_make_vec_max_episode_steps_longer_than_the_default_timeout():
    venv = gym.make_vec(ENV_ID, num_envs=1, max_episode_steps=2000)
    assert venv.core.episode_steps == 2000
    assert venv.config.termination.episode_length_s == pytest.approx(40.0)
    venv.close()


def test_make_vec_max_episode_steps_agrees_with_an_episode_length_or_is_refused():
    venv = gym.make_vec(ENV_ID, num_envs=1, max_episode_steps=50,
                        termination={"episode_length_s": 1.0})  # fmt: skip
    assert venv.core.episode_steps == 50
    venv.close()
    with pytest.raises(ValueError, match=r"^max_episode_steps=30 and termination__episode_len"):
        gym.make_vec(ENV_ID, num_envs=1, max_episode_steps=30, termination__episode_length_s=1.0)
    with pytest.raises(ValueError, match="max_episode_steps must be an integer >= 1"):
        gym.make_vec(ENV_ID, num_envs=1, max_episode_steps=0)
    venv = gym.make_vec(ENV_ID, num_envs=1, max_episode_steps=-1)  # Gymnasium's "no limit"
    assert venv.core.episode_steps == 1000
    venv.close()


def test_make_with_a_shorter_max_episode_steps_truncates_first_with_no_reason():
    env = gym.make(ENV_ID, max_episode_steps=5)
    env.reset(seed=0)
    assert _steps_to_end(env, 20) == (5, False, True, None)
    env.close()


def test_make_passes_max_episode_steps_to_its_time_limit_only():
    """Gymnasium never tells the env: a longer limit takes the episode length as well (the
    docstring says so)."""
    env = gym.make(ENV_ID, max_episode_steps=20, termination__episode_length_s=0.2)
    assert env.unwrapped.spec.max_episode_steps is None
    env.reset(seed=0)
    assert _steps_to_end(env, 30) == (10, False, True, "timeout")
    env.close()
    env = gym.make(ENV_ID, max_episode_steps=20, termination__episode_length_s=0.4)
    env.reset(seed=0)
    assert _steps_to_end(env, 30) == (20, False, True, "timeout")
    env.close()


# ------------------------------------------------------------------------ model edits
def _edit(model) -> None:
    model.geom_friction[0, 0] = 0.1
    model.body_mass[1] *= 2.0
    model.actuator_gainprm[0, 0] = 80.0
    model.opt.gravity[2] = -5.0


def test_model_edits_survive_a_reset_without_randomization():
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    m = env.unwrapped.model
    mass = m.body_mass[1] * 2.0
    _edit(m)
    env.reset(seed=0)
    assert m.geom_friction[0, 0] == 0.1 and m.body_mass[1] == mass
    assert m.actuator_gainprm[0, 0] == 80.0 and m.opt.gravity[2] == -5.0
    obs_edited = env.step(np.zeros(12))[0]
    plain = gym.make(ENV_ID)
    plain.reset(seed=0)
    assert not np.allclose(obs_edited, plain.step(np.zeros(12))[0])  # the physics uses them
    env.close()
    plain.close()


def test_a_randomized_reset_samples_around_the_nominal_model_and_keeps_other_fields():
    env, twin = gym.make(ENV_ID, randomize=True), gym.make(ENV_ID, randomize=True)
    env.reset(seed=0)
    m = env.unwrapped.model
    _edit(m)
    env.reset(seed=5)
    twin.reset(seed=5)
    t = twin.unwrapped.model
    for field in ("geom_friction", "body_mass", "body_inertia", "actuator_gainprm",
                  "actuator_biasprm", "actuator_forcerange"):  # fmt: skip
        np.testing.assert_array_equal(getattr(m, field), getattr(t, field), err_msg=field)
    assert m.opt.gravity[2] == -5.0
    env.close()
    twin.close()


# ----------------------------------------------------------------------- honest ids
@pytest.mark.parametrize(
    ("kwargs", "says"),
    [
        ({"robot": "go2w", "skill": "FrontFlip"}, "made with robot='go2w', skill='FrontFlip'"),
        ({"skill": "Bound"}, "made with skill='Bound': the env is MimicGo2-Bound-v0"),
        ({"robot": "Go2W"}, "the env is MimicGo2W-Trot-v0 though its id says MimicGo2-Trot-v0"),
    ],
)
@pytest.mark.parametrize("how", ["make", "make_vec"])
def test_robot_or_skill_against_the_id_warns(how, kwargs, says):
    with pytest.warns(UserWarning, match="keep run names honest") as record:
        env = gym.make(ENV_ID, **kwargs) if how == "make" else gym.make_vec(ENV_ID, **kwargs)
    assert any(says in str(w.message) for w in record)
    env.close()


@pytest.mark.parametrize(
    ("id_", "kwargs"),
    [(ENV_ID, {}), (ENV_ID, {"robot": "go2", "skill": "Trot"}), (ENV_ID, {"robot": "Go2"}),
     ("MimicGo2-Custom-v0", {"skill": "Trot"})],
)  # fmt: skip
def test_arguments_that_agree_with_the_id_do_not_warn(id_, kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        gym.make(id_, **kwargs).close()


def test_a_custom_id_with_another_robot_warns():
    with pytest.warns(UserWarning, match="the env is MimicGo2W-Custom-v0 though its id says"):
        gym.make("MimicGo2-Custom-v0", robot="go2w", skill="Trot").close()


# --------------------------------------------------------------- vector env attributes
@pytest.fixture
def pair():
    """The batched env and Gymnasium's SyncVectorEnv of the same id, both reset alike."""
    ours = gym.make_vec(ENV_ID, num_envs=2)
    sync = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="sync")
    for v in (ours, sync):
        v.reset(seed=[4, 9])
    yield ours, sync
    ours.close()
    sync.close()


def test_get_attr_gives_one_value_per_robot_as_sync_vector_env(pair):
    ours, sync = pair
    for name in ("dt", "max_imitation_reward", "render_mode", "np_random_seed"):
        assert ours.get_attr(name) == sync.get_attr(name), name
    assert ours.get_attr("action_space") == sync.get_attr("action_space")
    assert ours.get_attr("robot_spec")[1] is ours.robot_spec
    models = ours.get_attr("model")
    assert len(models) == 2 and models[0] is ours.core.backend.models[0]
    rngs = ours.get_attr("np_random")
    np.testing.assert_array_equal(rngs[1].random(3), sync.get_attr("np_random")[1].random(3))
    with pytest.raises(AttributeError, match=r"get_attr\('nope'\): not an attribute.*model"):
        ours.get_attr("nope")


def test_get_attr_answers_every_public_mimic_env_attribute_as_sync_does(pair):
    """MimicEnv's documented attributes (frame_skip, leg_action_scale, metadata) come one per
    robot, as from SyncVectorEnv; spec and data, which have no per-robot value here, name
    what to use instead."""
    ours, sync = pair
    assert ours.get_attr("frame_skip") == sync.get_attr("frame_skip") == (5, 5)
    for a, b in zip(ours.get_attr("leg_action_scale"), sync.get_attr("leg_action_scale"),
                    strict=True):  # fmt: skip
        np.testing.assert_array_equal(a, b)
    assert ours.get_attr("metadata") == sync.get_attr("metadata")
    assert ours.get_attr("metadata")[0]["render_fps"] == 50
    assert ours.call("frame_skip") == (5, 5)
    with pytest.raises(AttributeError, match=r"get_attr\('spec'\): .*envs.spec.*gym.spec"):
        ours.get_attr("spec")
    with pytest.raises(AttributeError, match=r"get_attr\('data'\): .*vectorization_mode="):
        ours.get_attr("data")


def test_call_reference_target_matches_sync_vector_env(pair):
    ours, sync = pair
    for a, b in zip(ours.call("reference_target", 3), sync.call("reference_target", 3),
                    strict=True):  # fmt: skip
        for key in a:
            np.testing.assert_allclose(a[key], b[key], atol=1e-12, err_msg=key)
    assert ours.call("set_state_from_reference") == (None, None)
    assert ours.call("dt") == (ours.dt, ours.dt)
    with pytest.raises(AttributeError, match="reference_target and set_state_from_reference"):
        ours.call("step")


def test_set_attr_and_render_are_refused_in_one_line():
    venv = gym.make_vec(ENV_ID, num_envs=2)
    with pytest.raises(NotImplementedError, match=r"^MimicVecEnv.set_attr\('dt', ...\) is not"):
        venv.set_attr("dt", 0.01)
    with pytest.raises(NotImplementedError, match='vectorization_mode="sync"'):
        venv.render()
    venv.close()
    with pytest.raises(ValueError, match='vectorization_mode="sync", render_mode="rgb_array"'):
        gym.make_vec(ENV_ID, num_envs=2, render_mode="rgb_array")


# ---------------------------------------------------------------------- vector seeds
def test_np_random_seed_after_a_list_of_seeds_is_the_tuple():
    venv = gym.make_vec(ENV_ID, num_envs=3)
    venv.reset(seed=[10, 11, 12])
    assert venv.np_random_seed == (10, 11, 12)
    venv.reset(seed=[None, 5, None])  # None keeps a robot's generator and so its seed
    assert venv.np_random_seed == (10, 5, 12)
    venv.reset(seed=7)  # an int: VectorEnv's own seed, robots seeded 7, 8, 9
    assert venv.np_random_seed == 7 and venv.get_attr("np_random_seed") == (7, 8, 9)
    venv.close()
    fresh = gym.make_vec(ENV_ID, num_envs=2)
    fresh.reset(seed=[None, 3])
    assert fresh.np_random_seed == (-1, 3)  # -1: Gymnasium's "seed unknown"
    fresh.close()


@pytest.mark.parametrize("seed", [True, "7", 1.5])
def test_a_seed_that_is_no_int_or_list_is_one_clear_error(seed):
    venv = gym.make_vec(ENV_ID, num_envs=2)
    with pytest.raises(TypeError, match=r"takes an int, a list of 2 ints \(or None\), or None"):
        venv.reset(seed=seed)
    venv.reset(seed=np.array([3, 4]))  # an array of seeds is a list of them
    assert venv.np_random_seed == (3, 4)
    venv.close()


# -------------------------------------------------------------------- keyword errors
@pytest.mark.parametrize(("key", "suggestion"), [("width", "'render__width'"),
                                                 ("frame_skip", "'sim__frame_skip'"),
                                                 ("enabled", "'randomization__enabled' or "
                                                             "'noise__enabled'")])  # fmt: skip
def test_a_bare_field_name_suggests_its_group_key(key, suggestion):
    with pytest.raises(UnknownConfigKeyError) as exc:
        gym.make(ENV_ID, render_mode="rgb_array", **{key: 1})
    assert f"unexpected keyword argument {key!r} for {ENV_ID}; did you mean {suggestion}?" in str(
        exc.value
    )


def test_eureka_make_vec_takes_max_episode_steps():
    import reference_gen.eureka  # noqa: F401  (registers the Eureka ids)

    venv = gym.make_vec("EurekaGo2-Bound-v0", num_envs=2, max_episode_steps=33)
    try:
        assert venv.unwrapped.core.episode_steps == 33
    finally:
        venv.close()


def test_a_closed_env_says_so_for_its_model_data_render_and_reference_state():
    env = gym.make(ENV_ID, render_mode="rgb_array")
    env.reset(seed=0)
    env.close()
    u = env.unwrapped
    for call in (lambda: u.model, lambda: u.data, env.render, u.set_state_from_reference):
        with pytest.raises(gym.error.ClosedEnvironmentError, match="make a new one"):
            call()
    venv = gym.make_vec(ENV_ID, num_envs=2)
    venv.close()
    for call in (lambda: venv.get_attr("model"), lambda: venv.call("reference_target")):
        with pytest.raises(gym.error.ClosedEnvironmentError, match=r"gym\.make_vec"):
            call()
