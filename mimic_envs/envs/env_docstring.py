"""The tables and sizes quoted in ``MimicEnv``'s docstring, filled in from the tables that
define them (the observation channels, the reward terms, the episode endings), so that the
docstring cannot drift from the code."""

from __future__ import annotations

import dataclasses
import textwrap
from typing import Any

from mimic_envs.envs import observations, rewards
from mimic_envs.envs.config import ObservationConfig, RewardConfig, TerminationConfig
from mimic_envs.envs.endings import ENDINGS

__all__ = ["fill_docstring", "indent"]


def indent(text: str) -> str:
    """``text`` indented to a class docstring's body (every line after the first)."""
    return text.replace("\n", "\n    ")


def _doc_sizes() -> dict[str, str]:
    """The observation sizes the docstring quotes, from the channel table (Go2 / Go2-W)."""
    oc = ObservationConfig()
    layouts = observations.robot_layouts(len(oc.lookahead_steps), oc.history_length)
    go2, go2w = layouts

    def pair(size: Any) -> str:
        return f"{size(go2)} (Go2) / {size(go2w)} (Go2-W)"

    return {
        "{teacher_sizes}": pair(lambda lay: lay.teacher_size),
        "{student_sizes}": pair(lambda lay: lay.student_size),
        "{privileged_size}": str(len(go2.privileged_index)),
        "{frame_sizes}": pair(lambda lay: len(lay.student_proprio_index)),
        "{history}": str(oc.history_length),
        "{observation_table}": indent(observations.markdown_table(len(oc.lookahead_steps),
                                                                   oc.history_length)),
        "{reward_table}": indent(rewards.markdown_table(
            rewards.RewardParams.from_config(RewardConfig()))),
        "{lookahead}": ", ".join(f"+{k}" for k in oc.lookahead_steps),
        "{endings}": indent(_endings_list()),
    }  # fmt: skip


def _endings_list() -> str:
    """The docstring's list of episode endings, from :data:`~.endings.ENDINGS`."""
    defaults = dataclasses.asdict(TerminationConfig())
    items = (
        f'- ``"{e.name}"`` ({"truncated" if e.truncates else "terminated"}'
        f"{', a failure' if e.failure else ''}): {e.meaning.format(**defaults)};"
        for e in ENDINGS
    )
    return "\n".join(textwrap.fill(item, 92, subsequent_indent="  ") for item in items)


def fill_docstring(doc: str) -> str:
    """``doc`` with every ``{placeholder}`` of :func:`_doc_sizes` replaced."""
    for key, value in _doc_sizes().items():
        doc = doc.replace(key, value)
    return doc
