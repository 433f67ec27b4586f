"""`gym.make("Eureka…", reward=...)`: the dry run calls the program again on the same step
(bitwise the same outputs), and ``randomize`` takes a bool only."""

from __future__ import annotations

import gymnasium as gym
import pytest

import mimic_envs  # noqa: F401
from reference_gen.eureka.reward_program import RewardProgramError

ADDRESS_DEPENDENT = """
import numpy as np


class C:
    pass


def compute_reward(s):
    k = int(repr(C())[-5:-1], 16) % 97  # an object's address: another at every call
    r = np.zeros(len(s.base_pos)) + k
    return r, {"k": r}
"""


def test_a_program_whose_output_changes_between_calls_is_refused():
    with pytest.raises(RewardProgramError, match=r"not deterministic: .* on its third call") as e:
        gym.make("EurekaGo2-Trot-v0", reward=ADDRESS_DEPENDENT)
    assert e.value.kind == "nondeterministic"


def test_randomize_takes_a_bool_only():
    with pytest.raises((TypeError, ValueError), match="randomize"):
        gym.make("EurekaGo2-Trot-v0", randomize="False")
