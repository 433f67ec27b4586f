"""Tables and figures pasted into the docs or written into docstrings are the code's own."""

from __future__ import annotations

from pathlib import Path

from mimic_envs.envs import MimicEnv
from mimic_envs.envs.config import ObservationConfig
from mimic_envs.envs.endings import ENDINGS

ROOT = Path(__file__).resolve().parents[2]


def _table_block(text: str, header: str) -> str:
    """The markdown table of ``text`` that starts with the line ``header``."""
    lines = text.splitlines()
    start = lines.index(header)
    end = next((k for k in range(start, len(lines)) if not lines[k].startswith("|")), len(lines))
    return "\n".join(lines[start:end])


def test_the_eureka_doc_table_is_the_observation_table_of_the_eureka_envs():
    from reference_gen.eureka.env_observations import markdown_table

    table = markdown_table()
    doc = (ROOT / "docs" / "eureka.md").read_text(encoding="utf-8")
    assert _table_block(doc, table.splitlines()[0]) == table


def _doc() -> str:
    return " ".join((MimicEnv.__doc__ or "").split())


def test_the_lookahead_steps_in_the_docstring_are_the_config_default():
    steps = ", ".join(f"+{k}" for k in ObservationConfig().lookahead_steps)
    assert f"the lookahead rows are {steps} steps ahead" in _doc()


def test_the_docstring_lists_every_ending_with_its_kind():
    doc = _doc()
    for e in ENDINGS:
        kind = "truncated" if e.truncates else "terminated"
        assert f'``"{e.name}"`` ({kind}{", a failure" if e.failure else ""}):' in doc
    assert "{" not in doc.split("## Episode End")[1].split("## Arguments")[0]
