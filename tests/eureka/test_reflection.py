"""The reward reflection's episode-return line: only checkpoints at which an episode finished."""

from __future__ import annotations

import pytest

from mimic_envs.robots import load
from reference_gen.eureka.fitness import Fitness
from reference_gen.eureka.reflection import reflection_text
from reference_gen.eureka.replay import standing_still
from reference_gen.eureka.training import CandidateTraining


def return_line(episodes: list[int] | None) -> str:
    info = {} if episodes is None else {"episodes": episodes}
    training = CandidateTraining(
        checkpoints=(100, 200, 300),
        episode_return=(1.0, 5.0, 9.0),
        components={"speed": (0.1, 0.2, 0.3)},
        final_rollout=standing_still(load("go2"), 3),
        env_steps=300,
        info=info,
    )
    text = reflection_text(training, Fitness(0.1, False, 0.0))
    return next(line for line in text.splitlines() if line.startswith("episode_return: ["))


@pytest.mark.parametrize("episodes", [None, [2, 1, 4]])
def test_every_checkpoint_counts_when_episodes_finished(episodes):
    line = return_line(episodes)
    assert line == "episode_return: [1, 5, 9], max 9, mean 5, min 1, trend 8 (rising)"


def test_checkpoints_without_a_finished_episode_are_left_out():
    line = return_line([0, 3, 2])
    assert line.startswith("episode_return: [5, 9], max 9, mean 7, min 5, trend 4")
    assert line.endswith("; 1 checkpoint(s) without a finished episode left out")


def test_no_finished_episode_is_labelled_as_returns_so_far():
    line = return_line([0, 0, 0])
    assert line.startswith("episode_return: [1, 5, 9]")
    assert "no episode had finished at any checkpoint: these are returns so far" in line
