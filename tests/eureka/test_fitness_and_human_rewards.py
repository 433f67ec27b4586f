"""Every built-in skill: its fitness and its hand-written reward prefer its reference replay
to standing still."""

from __future__ import annotations

import pytest

from mimic_envs import references
from reference_gen.eureka.fitness import FITNESS, evaluate_fitness
from reference_gen.eureka.human_rewards import human_reward, human_reward_skills
from reference_gen.eureka.replay import replay_pair
from reference_gen.eureka.reward_runner import (
    SandboxRewardRunner,
    evaluate_rollout,
    validate_reward_program,
)

SKILLS = sorted(FITNESS)


def test_every_built_in_skill_has_a_fitness_and_a_human_reward():
    built_in = {(e.robot, e.skill) for e in references.list_references()}
    assert set(FITNESS) == built_in
    assert {(r, s) for r in ("go2", "go2w") for s in human_reward_skills(r)} == built_in
    for fn in FITNESS.values():
        assert "success" in (fn.__doc__ or "")


@pytest.mark.parametrize("robot, skill", SKILLS)
def test_fitness_ranks_the_reference_above_standing_still(robot, skill):
    replay, stand = replay_pair(references.load(robot, skill))
    fit_replay, fit_stand = evaluate_fitness(replay), evaluate_fitness(stand)
    assert fit_replay.value > fit_stand.value
    assert fit_replay.success and not fit_stand.success


@pytest.mark.parametrize("robot, skill", SKILLS)
def test_human_reward_prefers_the_reference_to_standing_still(robot, skill, sandbox):
    source = human_reward(robot, skill)
    assert validate_reward_program(source, robot, sandbox=sandbox) == []
    replay, stand = replay_pair(references.load(robot, skill))
    runner = SandboxRewardRunner(source, sandbox=sandbox)
    on_replay, on_stand = evaluate_rollout(runner, replay), evaluate_rollout(runner, stand)
    assert on_replay.total > on_stand.total
    assert on_replay.reward.shape == (replay.num_steps, 1)


def test_unknown_skill_names_the_known_ones():
    with pytest.raises(ValueError, match=r"built-in ones: .*FrontFlip"):
        human_reward("go2w", "Moonwalk")
    with pytest.raises(ValueError, match="built-in: Trot, Bound"):
        evaluate_fitness(replay_pair(references.load("go2", "Trot"))[0], "Moonwalk")
