"""`MimicEnvConfig`: overrides in every form, unknown keys and bad values rejected."""

from __future__ import annotations

import dataclasses

import pytest
from field_docs import undocumented_fields

from mimic_envs.envs import MimicEnvConfig, make_config
from mimic_envs.envs.config import GROUPS, RewardConfig, UnknownConfigKeyError, valid_keys


def test_every_field_is_typed_and_documented_with_a_default():
    undocumented = []
    for group in dataclasses.fields(MimicEnvConfig):
        sub = group.default_factory()
        for f in dataclasses.fields(sub):
            assert f.type, f"{group.name}.{f.name} has no type"
            assert (
                f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING
            )
        undocumented += [f"{group.name}__{name}" for name in undocumented_fields(type(sub))]
    assert undocumented == [], "fields without a docstring below them"
    assert "reward__joint_pos_weight" in valid_keys() and len(GROUPS) == 9


def test_the_docstring_check_sees_a_missing_docstring():
    @dataclasses.dataclass
    class Half:
        documented: int = 1
        """One."""
        bare: float = 2.0
        also_bare: str = ""

    assert undocumented_fields(Half) == ["also_bare", "bare"]


def test_override_forms_agree():
    a = make_config(reward__joint_pos_weight=0.6, sim__frame_skip=10)
    b = make_config(reward={"joint_pos_weight": 0.6}, sim={"frame_skip": 10})
    c = make_config({"reward": {"joint_pos_weight": 0.6}, "sim": {"frame_skip": 10}})
    d = make_config(MimicEnvConfig(reward=RewardConfig(joint_pos_weight=0.6)), sim__frame_skip=10)
    assert a == b == c == d
    assert a.reward.joint_pos_weight == 0.6 and a.reward.joint_vel_weight == 0.1
    assert make_config(a, reward__joint_vel_weight=0.2).reward.joint_pos_weight == 0.6


def test_unknown_keys_list_the_valid_ones():
    with pytest.raises(ValueError, match=r"did you mean 'reward__joint_pos_weight'\?"):
        make_config(reward__joint_pos_wieght=0.6)
    with pytest.raises(ValueError, match=r"valid groups are sim, control, reward"):
        make_config(rewards__joint_pos_weight=0.6)
    with pytest.raises(ValueError, match="unexpected keyword argument 'frameskip'"):
        make_config(frameskip=4)
    with pytest.raises(TypeError):  # also a TypeError, like any unexpected keyword argument
        make_config(frameskip=4)
    assert issubclass(UnknownConfigKeyError, ValueError)


def test_types_are_checked_and_coerced():
    cfg = make_config(
        reward__joint_pos_weight=1,
        observation__lookahead_steps=[2, 4],
        randomization__friction_range=[0.5, 1.0],
    )
    assert cfg.reward.joint_pos_weight == 1.0 and isinstance(cfg.reward.joint_pos_weight, float)
    assert cfg.observation.lookahead_steps == (2, 4) and cfg.randomization.friction_range == (
        0.5,
        1.0,
    )
    with pytest.raises(TypeError, match="reward__joint_pos_weight must be"):
        make_config(reward__joint_pos_weight="high")
    with pytest.raises(TypeError, match="sim__frame_skip"):
        make_config(sim__frame_skip=2.5)
    with pytest.raises(TypeError):
        make_config(reference__init_phase="middle")


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("sim__frame_skip", 0),
        ("observation__history_length", -1),
        ("observation__lookahead_steps", (0,)),
        ("randomization__friction_range", (1.0, 0.5)),
        ("reward__soft_torque_limit", 1.5),
        ("termination__episode_length_s", 0.0),
        ("reward__root_pos_scale", -1.0),
    ],
)
def test_values_are_validated(key, value):
    with pytest.raises(ValueError, match=key):
        make_config(**{key: value})


def test_env_uses_its_config(make_env):
    env = make_env(
        "go2_trot",
        sim__frame_skip=10,
        obs_mode="student",
        observation__history_length=3,
        observation__lookahead_steps=(2,),
    )
    assert env.unwrapped.frame_skip == 10 and env.unwrapped.dt == pytest.approx(0.04)
    assert env.unwrapped.config.observation.mode == "student"
    lay = env.unwrapped.obs_layout
    assert lay["history"].stop - lay["history"].start == 3 * 42
    teacher = make_env("go2_trot", observation__lookahead_steps=(2,))
    assert teacher.observation_space.shape == (191 - 30,)
    with pytest.raises(ValueError, match="valid fields of 'reward'"):
        make_env("go2_trot", reward__nope=1.0)
    with pytest.raises(ValueError, match="render_mode"):
        make_env("go2_trot", render_mode="human")


def test_action_scale_override(make_env):
    env = make_env("go2_trot", control__action_scale=0.25)
    assert (env.unwrapped.leg_action_scale == 0.25).all()
    with pytest.raises(ValueError, match="one number or 12"):
        make_env("go2_trot", control__action_scale=(0.1, 0.2))
