"""Every Python and shell block of README.md runs as written, in order, on a fresh MIMIC_HOME.

What is left out, and why, is marked in the README itself with an HTML comment on the line
above the block (invisible when rendered):

* ``<!-- readme-test: skip (reason) -->`` — the Quick-start line (it installs packages and
  ends in ``mimic demo``, which ``tests/test_demo.py`` runs end to end), the API-key block, the
  ``mimic keyframe`` / ``mimic view`` servers (which run until stopped; ``tests/ui`` starts
  them and drives them in a real browser) and the ``mimic eureka`` search (it trains PPO;
  ``tests/eureka/test_cli_eureka.py`` runs it end to end);
* ``<!-- test-command: ... -->`` — the test suite's own command (it would run this test).

The one change made to the blocks that run: the long jobs get tiny budgets (:data:`TINY`):
``mimic demo`` / ``train`` / ``distill`` train for 2048 steps instead of their ``--steps``,
``mimic train`` on 2 s episodes instead of 20 (recorded with the policy, so the student
distilled from it and ``mimic eval``, whose video is one episode, get them too), and
``mimic eval`` runs one episode of each kind. Everything else runs verbatim, in one
scratch folder (so ``runs/trot`` written by one line is there for the next), with ``mimic``
running this checkout's code.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
SKIP_MARKERS = ("<!-- readme-test: skip", "<!-- test-command")
TINY = {
    "demo": "--steps 2048 --episodes 1 --no-progress",
    "train": "--steps 2048 --no-progress --env-arg termination__episode_length_s=2",
    "distill": "--steps 2048 --no-progress",
    "eval": "--episodes 1 --robustness-episodes 1",
}
"""Options put in front of the README's own, per ``mimic`` subcommand (``--steps`` replaced)."""
LANGUAGES = {"bash": "shell", "sh": "shell", "python": "python"}


def readme_blocks() -> list[tuple[int, str, str, bool]]:
    """(line number, language, code, skipped) of every Python and shell block, in order."""
    blocks, lines = [], README.read_text().splitlines()
    i = 0
    while i < len(lines):
        m = re.fullmatch(r"```(\w+)\s*", lines[i])
        if not m:
            i += 1
            continue
        start, lang = i, m.group(1)
        end = next(j for j in range(i + 1, len(lines)) if lines[j].startswith("```"))
        above = next((lines[j] for j in range(start - 1, -1, -1) if lines[j].strip()), "")
        if lang in LANGUAGES:
            skipped = above.strip().startswith(SKIP_MARKERS)
            blocks.append((start + 1, LANGUAGES[lang], "\n".join(lines[start + 1 : end]), skipped))
        i = end + 1
    return blocks


def shrink(line: str) -> str:
    """Give a ``mimic demo|train|distill|eval`` line its tiny budget (:data:`TINY`)."""
    m = re.match(r"(\s*mimic\s+)(\w+)(.*)", line)
    if not m or m.group(2) not in TINY:
        return line
    rest = re.sub(r"\s--steps[ =]\S+", "", m.group(3))
    return f"{m.group(1)}{m.group(2)} {TINY[m.group(2)]}{rest}"


def test_readme_blocks_are_found():
    blocks = readme_blocks()
    skipped = [b for b in blocks if b[3]]
    # install, test command, API key, the browser servers (tests/ui drives those) and the
    # Eureka search (tests/eureka/test_cli_eureka.py runs it)
    assert len(skipped) == 5, [b[0] for b in skipped]
    assert any("ANTHROPIC_API_KEY" in b[2] for b in skipped)
    assert any(b[2].startswith("mimic keyframe") for b in skipped)
    assert sum(not b[3] for b in blocks) >= 5
    assert shrink("mimic train X --steps 2000000 --out r  # c") == (
        "mimic train --steps 2048 --no-progress --env-arg termination__episode_length_s=2 "
        "X --out r  # c"
    )


@pytest.mark.slow
def test_every_readme_block_runs(tmp_path):
    work, home, bin_dir = tmp_path / "work", tmp_path / "mimic_home", tmp_path / "bin"
    for d in (work, home, bin_dir):
        d.mkdir()
    shim = bin_dir / "mimic"  # `mimic` runs this checkout, whatever is installed
    shim.write_text(f'#!/bin/sh\nexec "{sys.executable}" -m mimic_cli.main "$@"\n')
    shim.chmod(0o755)
    env = {
        **os.environ,
        "MIMIC_HOME": str(home),
        "PATH": f"{bin_dir}{os.pathsep}{os.environ['PATH']}",
        "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])),
        "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
    }
    env.pop("ANTHROPIC_API_KEY", None)
    ran = 0
    for line_no, lang, code, skipped in readme_blocks():
        if skipped:
            continue
        if lang == "shell":
            script = "\n".join(shrink(line) for line in code.splitlines())
            cmd = ["bash", "-euo", "pipefail", "-c", script]
        else:
            cmd = [sys.executable, "-c", code]
        out = subprocess.run(
            cmd, cwd=work, env=env, capture_output=True, text=True, timeout=900, check=False
        )
        assert out.returncode == 0, (
            f"README.md block at line {line_no} failed ({out.returncode}):\n{code}\n"
            f"--- stdout\n{out.stdout[-3000:]}\n--- stderr\n{out.stderr[-3000:]}"
        )
        ran += 1
    assert ran >= 5
    assert (work / "trot_student.onnx").is_file()  # train -> distill -> export ran in order
    assert not (home / "references" / "go2w" / "MyFlip.npz").exists()  # `mimic remove` ran
