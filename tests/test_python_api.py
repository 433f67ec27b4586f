"""The Python API as a notebook uses it: a bad argument fails at once with one line, records
cannot be edited into an invalid state, and library calls leave the caller's state alone."""

from __future__ import annotations

import doctest
import importlib
import json
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest

import mimic_envs  # noqa: F401  (registers the Mimic ids)
from mimic_envs import references, robots
from mimic_envs.baseline_policies import ZeroPolicy
from mimic_envs.envs.config import MimicEnvConfig, RewardConfig
from mimic_envs.evaluation import evaluate_policy
from reference_gen import check_program, run_unit_tests
from reference_gen.generation_request import GenerationOptions
from reference_gen.library.catalogue import load_program
from reference_gen.validation.report import TestResult

NAN, INF = float("nan"), float("inf")


# ------------------------------------------------------------ generation options, up front
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"frames": 1}, "frames must be an integer >= 2"),
        ({"frames": 150.5}, "frames must be an integer >= 2"),
        ({"token_budget": -1}, "token_budget must be a positive number"),
        ({"token_budget": 0}, "token_budget must be a positive number"),
        ({"backend": "openai"}, "unknown LLM backend 'openai'; choose one of anthropic, offline"),
    ],
)
def test_generation_options_refuse_bad_values_when_built(kwargs, match):
    with pytest.raises(ValueError, match=match) as caught:
        GenerationOptions(**kwargs)
    assert "\n" not in str(caught.value)


def test_generation_options_keep_the_good_values():
    assert GenerationOptions(backend="custom").backend == "custom"  # a client passed in
    options = GenerationOptions(backend="offline", frames=2, token_budget=None)
    assert (options.frames, options.token_budget) == (2, None)
    assert type(GenerationOptions(frames=np.int64(150)).frames) is int  # JSON-ready


# ------------------------------------------------------------ non-finite config values
@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("reward__joint_pos_weight", NAN),
        ("termination__episode_length_s", NAN),
        ("reward__joint_pos_scale", INF),
        ("randomization__friction_range", (0.5, INF)),
    ],
)
def test_env_config_refuses_nan_and_inf_naming_the_key(key, value):
    with pytest.raises(ValueError, match=rf"config {key} must be a finite number") as caught:
        gym.make("MimicGo2-Trot-v0", **{key: value})
    assert "\n" not in str(caught.value)


def test_env_config_built_directly_refuses_numpy_nan():
    with pytest.raises(ValueError, match="reward__joint_pos_weight must be a finite"):
        MimicEnvConfig(reward=RewardConfig(joint_pos_weight=np.float32("nan")))
    MimicEnvConfig()  # the defaults are finite


@pytest.mark.parametrize("name", ["sb3-ppo", "dagger"])
@pytest.mark.parametrize(("key", "value"), [("learning_rate", NAN), ("obs_clip", INF)])
def test_trainer_overrides_refuse_nan_and_inf(name, key, value):
    pytest.importorskip("torch")
    from mimic_envs.trainers import get_trainer

    with pytest.raises(ValueError, match=rf"config key {key} must be a finite number"):
        get_trainer(name).make_config("MimicGo2-Trot-v0", {key: value})


def test_ppo_config_built_directly_refuses_nan():
    from mimic_envs.trainers.ppo_config import PPOConfig

    with pytest.raises(ValueError, match="PPOConfig key gamma must be a finite number"):
        PPOConfig(gamma=NAN)


# ------------------------------------------------------------ fit_minibatch warns
def test_fit_minibatch_warns_instead_of_printing(capsys):
    from mimic_envs.trainers.ppo_config import PPOConfig, fit_minibatch

    with pytest.warns(UserWarning, match="minibatch_size 1024 cannot exceed .* using 128"):
        cfg = fit_minibatch(PPOConfig(num_envs=4, num_steps=32, minibatch_size=1024))
    assert cfg.minibatch_size == 128
    assert capsys.readouterr().err == ""


# ------------------------------------------------------------ Reference
def test_reference_meta_is_read_only_and_with_meta_edits_a_copy():
    ref = references.load("go2", "Trot")
    for edit in (
        lambda m: m.__setitem__("duration_s", 5),
        lambda m: m.update(skill="X"),
        lambda m: m.setdefault("new", 1),
        lambda m: m.pop("prompt"),
        lambda m: m.__delitem__("skill"),
        lambda m: m.clear(),
    ):
        with pytest.raises(TypeError, match=r"read-only; use ref\.with_meta"):
            edit(ref.meta)
    assert ref.duration_s == references.load("go2", "Trot").duration_s
    longer = ref.with_meta(duration_s=5.0)
    assert longer.duration_s == 5.0 and ref.duration_s != 5.0
    editable = dict(ref.meta)
    editable["skill"] = "Mine"  # a plain dict of it is the caller's
    assert ref.skill == "Trot"


def test_reference_meta_is_a_deep_copy_that_pickles_and_dumps():
    ref = references.load("go2", "Trot")
    nested = {"note": ["a"]}
    own = ref.with_meta(extra=nested)
    nested["note"].append("b")  # the caller's dict stays the caller's
    assert own.meta["extra"] == {"note": ["a"]}
    back = pickle.loads(pickle.dumps(own))
    assert back.meta == own.meta and back.fingerprint == own.fingerprint
    with pytest.raises(TypeError, match="read-only"):
        back.meta["skill"] = "X"
    assert json.loads(json.dumps(own.meta))["skill"] == "Trot"
    assert own.copy().meta == own.meta and own.copy().meta is not own.meta


@pytest.mark.parametrize("phase", [NAN, np.array([0.2, INF])])
def test_reference_sample_refuses_a_non_finite_phase(phase):
    ref = references.load("go2", "Trot")
    with pytest.raises(ValueError, match="phase must be a finite number"):
        ref.sample(phase)
    assert ref.sample(0.5).phase == 0.5


# ------------------------------------------------------------ evaluate_policy
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"episodes": -1}, "episodes must be an integer >= 1, got -1"),
        ({"episodes": 0}, "episodes must be an integer >= 1, got 0"),
        ({"episodes": 1, "robustness_episodes": -2}, "robustness_episodes must be .* >= 0"),
    ],
)
def test_evaluate_policy_refuses_bad_episode_counts(kwargs, match):
    with pytest.raises(ValueError, match=match):
        evaluate_policy("MimicGo2-Trot-v0", ZeroPolicy(12), **kwargs)


# ------------------------------------------------------------ check_program, run_unit_tests
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"config": "C9"}, "unknown unit-test configuration 'C9'"),
        ({"skill": "my skill"}, "skill name 'my skill' is not CamelCase"),
    ],
)
def test_check_program_refuses_bad_arguments_before_running(kwargs, match, monkeypatch):
    import reference_gen.validation.check as check

    def never(*args, **kwargs):
        raise AssertionError("the program ran")

    monkeypatch.setattr(check, "execute_program", never)
    with pytest.raises(ValueError, match=match):
        check_program(load_program("go2", "Trot"), "go2", **kwargs)


def test_run_unit_tests_refuses_another_robots_spec():
    ref = references.load("go2", "Trot")
    with pytest.raises(ValueError, match=r"for robot 'go2', the spec for 'go2w'") as caught:
        run_unit_tests(ref, spec=robots.load("go2w"))
    assert "\n" not in str(caught.value)


def test_test_result_is_not_collected_by_pytest():
    assert TestResult.__test__ is False
    assert [f.name for f in __import__("dataclasses").fields(TestResult)] == [
        "value",
        "passed",
        "message",
        "details",
    ]


# ------------------------------------------------------------ robots.load cache
def test_robots_load_reads_a_changed_model_file_again(tmp_path):
    source = robots.load("go2").xml_path.read_text()
    path = tmp_path / "my_go2.xml"
    path.write_text(source)
    first = robots.load("go2", path)
    assert robots.load("go2", path) is first  # unchanged: cached
    path.write_text(source.replace('name="go2"', 'name="go2_edited"', 1) + "\n<!-- edit -->\n")
    assert robots.load("go2", path) is not first


# ------------------------------------------------------------ OnnxPolicy without its json
def test_onnx_policy_alone_takes_env_id_and_obs_mode_from_its_metadata(tmp_path):
    pytest.importorskip("onnx")
    pytest.importorskip("onnxruntime")
    from mimic_envs.envs.observations import OBSERVATION_VERSION
    from mimic_envs.onnx_graph import Op, build_onnx
    from mimic_envs.onnx_policy import OnnxPolicy

    metadata = {"observation_version": str(OBSERVATION_VERSION), "env_id": "MimicGo2-Trot-v0",
                "obs_mode": "teacher", "trainer": "sb3-ppo"}  # fmt: skip
    model = tmp_path / "m.onnx"
    model.write_bytes(build_onnx([Op("tanh")], 12, 12, "", metadata).SerializeToString())
    policy = OnnxPolicy(model)
    assert (policy.env_id, policy.obs_mode) == ("MimicGo2-Trot-v0", "teacher")
    assert policy.env_kwargs == {"obs_mode": "teacher"}
    bare = tmp_path / "other.onnx"
    bare.write_bytes(build_onnx([Op("tanh")], 3, 3, "someone's net").SerializeToString())
    assert (OnnxPolicy(bare).env_id, OnnxPolicy(bare).obs_mode) == ("", "student")


# ------------------------------------------------------------ KeyframeSession frames
def test_keyframe_session_warns_of_frames_coarser_than_the_control_step():
    from reference_gen.keyframes import KeyframeSession

    session = KeyframeSession("go2w", duration_s=1.0, cyclic=True, frames=20)
    with pytest.warns(UserWarning, match="20 frames sample the 1 s motion .* at least 51"):
        path = session.save("CoarseSway")
    assert path.is_file()
    fine = KeyframeSession("go2w", duration_s=1.0, cyclic=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fine.save("FineSway")


# ------------------------------------------------------------ docstring examples
@pytest.mark.parametrize(
    "module",
    [
        "mimic_envs.goal_observation",
        "mimic_envs.onnx_policy",
        "reference_gen.keyframes",
        "reference_gen.keyframes.session",
    ],
)
def test_docstring_examples_run(module):
    result = doctest.testmod(importlib.import_module(module), optionflags=doctest.ELLIPSIS)
    assert result.failed == 0
