"""The numbers `mimic eval` and the demo print: inference threads, distance travelled and the
words the summary puts beside them."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("torch")

import torch

from mimic_cli.demo_summary import randomized_quantities
from mimic_cli.glossary import FIGURES
from mimic_envs.envs.config import RandomizationConfig
from mimic_envs.evaluation import (
    THREAD_VARIABLES,
    EpisodeTrace,
    ZeroPolicy,
    distance_from_start,
    evaluate_policy,
    inference_threads,
    run_episode,
)


@pytest.fixture
def two_threads(monkeypatch):
    """torch at 2 intra-op threads and no thread variable set; the caller's count restored."""
    for name in THREAD_VARIABLES:
        monkeypatch.delenv(name, raising=False)
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    yield
    torch.set_num_threads(before)


class _ThreadRecorder(ZeroPolicy):
    """A zero policy that records torch's thread count at every action."""

    def __init__(self) -> None:
        super().__init__(12)
        self.seen: set[int] = set()

    def act(self, obs):
        self.seen.add(torch.get_num_threads())
        return super().act(obs)


def test_inference_threads_sets_one_and_restores(two_threads):
    with inference_threads():
        assert torch.get_num_threads() == 1
    assert torch.get_num_threads() == 2
    with pytest.raises(RuntimeError), inference_threads():
        raise RuntimeError("inside")
    assert torch.get_num_threads() == 2


def test_inference_threads_leaves_a_users_setting(two_threads, monkeypatch):
    with inference_threads(None):
        assert torch.get_num_threads() == 2
    monkeypatch.setenv("OMP_NUM_THREADS", "2")
    with inference_threads():
        assert torch.get_num_threads() == 2


def test_evaluate_policy_acts_on_one_thread_and_restores(two_threads):
    short = {"termination__episode_length_s": 0.2}
    policy = _ThreadRecorder()
    evaluate_policy("MimicGo2-Trot-v0", policy, episodes=1, robustness_episodes=1,
                    env_kwargs=short)  # fmt: skip
    assert policy.seen == {1} and torch.get_num_threads() == 2
    policy = _ThreadRecorder()
    evaluate_policy("MimicGo2-Trot-v0", policy, episodes=1, robustness_episodes=0,
                    env_kwargs=short, torch_threads=None)  # fmt: skip
    assert policy.seen == {2}


def test_distance_is_measured_from_the_reset_state():
    import gymnasium as gym

    env = gym.make("mimic_envs:MimicGo2-Trot-v0", termination__episode_length_s=0.1)
    trace = run_episode(env, ZeroPolicy(12), seed=0)
    env.reset(seed=0, options={"phase": 0.0})
    assert np.array_equal(trace.start_pos, env.unwrapped.data.qpos[:3])
    env.close()
    assert not np.array_equal(trace.start_pos, trace.base_pos[0])  # the first step moved it
    made = EpisodeTrace(start_pos=np.array([0.0, 0.0, 0.3]))
    made.base_pos = [np.array([1.0, 0.0, 0.3]), np.array([3.0, 4.0, 0.2])]
    assert distance_from_start(made) == 5.0


def test_glossary_says_what_distance_travelled_divides_by():
    text = FIGURES["distance_travelled"].definition
    assert "full episode" in text and "capped at 1" in text and "same time" not in text


def test_the_summary_lists_the_randomized_quantities_of_the_config(monkeypatch):
    words = randomized_quantities()
    assert "latency" not in words
    assert words == "friction, base mass, link masses, motor strength, PD gains"
    monkeypatch.setattr("mimic_cli.demo_summary._RANGE_WORDS", {})  # a range without a word
    ranges = [f.name for f in dataclasses.fields(RandomizationConfig) if f.name.endswith("_range")]
    assert randomized_quantities().split(", ") == [r.removesuffix("_range").replace("_", " ")
                                                   for r in ranges]  # fmt: skip
