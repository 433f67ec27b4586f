"""The reward-writer agent: its requests (system prompt ``ROLE: reward_writer``) and replies.

The first request of a search gives the task description and the step-view documentation,
pruned to what a reward needs (:func:`reference_gen.eureka.step_view.describe`). A later
iteration's request is Eureka's: the first user message, the best candidate's reply of the
previous iteration as the assistant turn, and the reward reflection on it as the new user
message. A failed candidate is retried with its reply and the error in the same way. The
templates are ``reference_gen/agents/prompts/reward_writer.md`` (system), ``reward_writer_user.md``,
``reward_reflection.md`` and ``reward_error.md``. A reply must hold exactly one ```python
block (:func:`reference_gen.agents.replies.extract_python`).
"""

from __future__ import annotations

from mimic_envs.robots import RobotSpec
from reference_gen.agents.replies import extract_python
from reference_gen.agents.requests import Request, load_prompt, render
from reference_gen.eureka.fitness import Fitness
from reference_gen.eureka.reflection import reflection_text
from reference_gen.eureka.reward_program import SUM_TOLERANCE, RewardProgramError
from reference_gen.eureka.step_view import describe
from reference_gen.eureka.training import CandidateTraining
from reference_gen.sandbox.isolated_function import MAX_TOP_LEVEL_S

__all__ = [
    "MAX_TOKENS",
    "ROLE",
    "error_request",
    "first_request",
    "parse_reply",
    "reflection_request",
    "system_prompt",
]

ROLE = "reward_writer"
MAX_TOKENS = 8000
"""``max_tokens`` of a reward-writer request."""


def system_prompt() -> str:
    """The reward writer's system prompt; its first line is ``ROLE: reward_writer``."""
    body = render(
        load_prompt("reward_writer"),
        sum_tolerance=f"{SUM_TOLERANCE:g}",
        top_level_ms=f"{MAX_TOP_LEVEL_S * 1e3:g}",
    )
    return f"ROLE: {ROLE}\n\n{body.strip()}\n"


def first_request(
    spec: RobotSpec,
    skill: str,
    task: str,
    *,
    duration_s: float | None = None,
    cyclic: bool | None = None,
) -> Request:
    """The first request of a search: the task and the pruned step-view documentation."""
    user = render(
        load_prompt("reward_writer_user"),
        robot_name=spec.env_name,
        robot=spec.name,
        skill=skill,
        task=task.strip(),
        step_view=describe(spec, skill=skill, duration_s=duration_s, cyclic=cyclic),
    )
    return Request(ROLE, system_prompt(), ({"role": "user", "content": user},), MAX_TOKENS)


def _follow_up(first: Request, reply: str, feedback: str) -> Request:
    messages = (
        first.messages[0],
        {"role": "assistant", "content": reply},
        {"role": "user", "content": feedback},
    )
    return Request(ROLE, first.system, messages, first.max_tokens)


def reflection_request(
    first: Request, best_reply: str, training: CandidateTraining, fitness: Fitness
) -> Request:
    """The next iteration's request: the best reply so far and the reflection on it."""
    feedback = render(
        load_prompt("reward_reflection"),
        env_steps=f"{training.env_steps:,}",
        num_checkpoints=len(training.checkpoints),
        reflection=reflection_text(training, fitness),
    )
    return _follow_up(first, best_reply, feedback.strip() + "\n")


def error_request(base: Request, failed_reply: str, error: RewardProgramError | str) -> Request:
    """A retry of a failed candidate: its reply and what went wrong, after ``base``'s first
    user message."""
    feedback = render(load_prompt("reward_error"), error=str(error))
    return _follow_up(base, failed_reply, feedback.strip() + "\n")


def parse_reply(text: str) -> str:
    """The reward program in a reply.

    Raises:
        ReplyFormatError: the reply does not hold exactly one closed ```python block.
    """
    return extract_python(text)
