"""A mistyped env keyword or config key is one line naming what was passed and the fix."""

from __future__ import annotations

import inspect

import gymnasium as gym
import pytest

import mimic_envs  # noqa: F401  (registers the env ids)
from mimic_envs.envs import MimicEnv, MimicVecEnv
from mimic_envs.envs.config import (
    ENV_KEYWORDS,
    VECTOR_ENV_KEYWORDS,
    ConfigValueTypeError,
    UnknownConfigKeyError,
    make_config,
    valid_keys,
)

ENV_ID = "MimicGo2-Trot-v0"


def _make(how: str, **kwargs):
    if how == "make":
        return gym.make(ENV_ID, **kwargs)
    return gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", **kwargs)


@pytest.mark.parametrize("how", ["make", "make_vec"])
@pytest.mark.parametrize(
    ("kwargs", "passed", "suggestion"),
    [
        ({"obs_mod": "student"}, "obs_mod", "obs_mode"),
        ({"randomise": True}, "randomise", "randomize"),
        ({"rewad__joint_pos_weight": 1.0}, "rewad__joint_pos_weight", "reward__joint_pos_weight"),
    ],
)
def test_unknown_keyword_names_it_and_the_closest(how, kwargs, passed, suggestion):
    with pytest.raises(UnknownConfigKeyError) as exc:
        _make(how, **kwargs)
    msg = str(exc.value)
    assert (
        f"unexpected keyword argument {passed!r} for {ENV_ID}; did you mean {suggestion!r}?" in msg
    )
    assert "keywords: obs_mode, randomize, reference" in msg and "group__field" in msg
    assert "\n" not in msg and isinstance(exc.value, TypeError | ValueError)


@pytest.mark.parametrize("how", ["make", "make_vec"])
def test_misspelled_field_suggests_one_field_not_all(how):
    with pytest.raises(UnknownConfigKeyError) as exc:
        _make(how, reward__joint_pos_weigth=1.0)
    msg = str(exc.value)
    assert (
        f"unexpected keyword argument 'reward__joint_pos_weigth' for {ENV_ID}; "
        "did you mean 'reward__joint_pos_weight'?"
    ) in msg
    assert "valid_keys('reward')" in msg and "reward__soft_torque_limit" not in msg
    assert "\n" not in msg


def test_field_suggestions_are_at_most_three_and_all_listed_only_when_none_is_close():
    with pytest.raises(UnknownConfigKeyError) as exc:
        make_config(reward={"joint_weight": 1.0})  # the group-dict form names group__field
    msg = str(exc.value)
    assert "'reward__joint_weight'" in msg and msg.count("'reward__joint_") == 4  # 1 + 3
    with pytest.raises(UnknownConfigKeyError, match="valid fields of 'reward' are: ") as exc:
        make_config(reward__nope=1.0)
    assert all(k in str(exc.value) for k in valid_keys("reward"))


@pytest.mark.parametrize("how", ["make", "make_vec"])
def test_bad_obs_mode_names_the_argument_passed(how):
    with pytest.raises(ConfigValueTypeError) as exc:
        _make(how, obs_mode="studnet")
    msg = str(exc.value)
    assert msg.startswith(
        "obs_mode must be one of 'teacher', 'student', 'dict'; got 'studnet' "
        "(did you mean 'student'?)"
    )
    assert "observation__mode" not in msg and isinstance(exc.value, ValueError)
    with pytest.raises(ConfigValueTypeError, match=r"^config observation__mode must be one of"):
        make_config(observation__mode="studnet")


def test_a_constructor_keyword_given_to_make_config_is_not_suggested_to_itself():
    with pytest.raises(UnknownConfigKeyError, match="num_threads is an argument of the env"):
        make_config(num_threads=2)


def test_keyword_lists_match_the_constructors():
    def keywords(cls):
        params = inspect.signature(cls.__init__).parameters.values()
        return {p.name for p in params if p.name != "self" and p.kind != p.VAR_KEYWORD}

    assert set(ENV_KEYWORDS) == keywords(MimicEnv) | {"num_threads"}  # popped from **overrides
    assert set(VECTOR_ENV_KEYWORDS) == keywords(MimicVecEnv)


def test_cli_env_arg_gives_the_same_one_line_error(capsys):
    from mimic_cli.main import main

    rc = main(["train", ENV_ID, "--env-arg", "obs_mod=student", "--steps", "10"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1
    assert err[0].startswith(
        f"error: unexpected keyword argument 'obs_mod' for {ENV_ID}; did you mean 'obs_mode'?"
    )


@pytest.mark.parametrize("how", ["make", "make_vec"])
@pytest.mark.parametrize(
    ("kwargs", "passed", "suggestion"),
    [
        # the cost's weight is joint_vel_cost_weight; joint_vel_weight is the kernel's
        ({"reward__cost_joint_vel_weight": 0.0}, "reward__cost_joint_vel_weight",
         "reward__joint_vel_cost_weight"),
        ({"cost_joint_vel_weight": 0.0}, "cost_joint_vel_weight", "reward__joint_vel_cost_weight"),
        ({"reward": {"cost_joint_vel": 0.0}}, "reward__cost_joint_vel",
         "reward__joint_vel_cost_weight"),
        ({"reward__reward_joint_pos_scale": 1.0}, "reward__reward_joint_pos_scale",
         "reward__joint_pos_scale"),
        ({"reward__cost_action_rate_weight": 0.0}, "reward__cost_action_rate_weight",
         "reward__action_rate_weight"),
    ],
)  # fmt: skip
def test_a_reward_term_name_suggests_the_terms_own_config_key(how, kwargs, passed, suggestion):
    with pytest.raises(UnknownConfigKeyError) as exc:
        _make(how, **kwargs)
    msg = str(exc.value)
    assert f"unexpected keyword argument {passed!r} for {ENV_ID}; did you mean {suggestion!r}?" in (
        msg
    )
    assert "rewards.markdown_table" in msg and "\n" not in msg


def test_the_reward_table_names_every_terms_config_keys():
    from mimic_envs.envs import rewards

    table = rewards.markdown_table(rewards.RewardParams.from_config(make_config().reward))
    header, _, *rows = table.splitlines()
    assert "config keys (w, k)" in header
    keys = set(valid_keys("reward"))
    for t, row in zip(rewards.TERMS, rows, strict=True):
        assert row.startswith(f"| {t.name} |")
        expected = [f"reward__{f}" for f in (t.weight_field, t.scale_field) if f]
        assert all(f"``{k}``" in row for k in expected) and set(expected) <= keys
    cost_row = next(r for r in rows if r.startswith("| cost_joint_vel |"))
    assert "``reward__joint_vel_cost_weight``" in cost_row
