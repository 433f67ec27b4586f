"""The timestamped folder of one Eureka search, written atomically, never overwritten.

Layout (``<root>/<robot>-<skill>-<YYYYmmdd-HHMMSS>[-<n>]/``)::

    config.json                      the search settings
    iter_00/cand_00/reply.md         the LLM reply (retries: cand_00_retry1/ ...)
    iter_00/cand_00/program.py       the reward program it held (when it held one)
    iter_00/cand_00/result.json      fitness, success, error, tokens, training curve and
                                     per-component statistics
    iter_00/summary.json             the iteration's candidates and its best
    best_program.py                  the best program so far (replaced atomically)
    summary.json                     every iteration's best fitness, success, tokens; the best
    transcript.json                  every request and response with its tokens

Every file is written to a temporary file in its folder, synced and renamed into place, so a
reader never sees half a file. A new search never reuses an existing folder.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from mimic_envs.ground.files import write_json_atomic, write_text_atomic

__all__ = ["RunFolder", "write_text_atomic"]


class RunFolder:
    """One search's folder, created fresh under ``root``.

    Args:
        root: the parent folder (created when missing).
        robot: registry robot name.
        skill: the skill searched for.
        clock: seconds since the epoch (injectable for tests); default now.
    """

    def __init__(self, root: str | Path, robot: str, skill: str, *, clock: float | None = None):
        root = Path(root)
        root.mkdir(parents=True, exist_ok=True)
        stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime(time.time() if clock is None else clock))
        base = f"{robot}-{skill}-{stamp}"
        for n in range(1000):
            path = root / (base if n == 0 else f"{base}-{n}")
            try:
                path.mkdir()
            except FileExistsError:
                continue
            self.path = path
            return
        raise FileExistsError(f"could not create a new run folder under {root} for {base}")

    def candidate_dir(self, iteration: int, index: int, retry: int) -> Path:
        """The folder of one candidate sample."""
        name = f"cand_{index:02d}" + (f"_retry{retry}" if retry else "")
        return self.path / f"iter_{iteration:02d}" / name

    def write_json(self, relative: str | Path, payload: Any) -> Path:
        """Write JSON at ``relative`` inside the run folder, atomically."""
        return write_json_atomic(self.path / relative, payload)

    def write_text(self, relative: str | Path, text: str) -> Path:
        """Write text at ``relative`` inside the run folder, atomically."""
        return write_text_atomic(self.path / relative, text)
