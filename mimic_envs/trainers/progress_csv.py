"""``tb/progress.csv``: the scalars a run logs, one row per update, in the file SB3's CSV logger
writes (so that both read alike), kept and cut back to the resume point of a resumed run."""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Any

from mimic_envs.ground.files import write_text_atomic

__all__ = ["PROGRESS_CSV", "ProgressRows"]


PROGRESS_CSV = "progress.csv"
"""``tb/progress.csv``: the scalars of every
:meth:`~mimic_envs.trainers.run_folder.RunFolder.log`, as SB3's CSV logger writes them
(``time/total_timesteps`` = env steps), which :mod:`mimic_envs.training_curves` plots."""


class ProgressRows:
    """The rows of one run's ``progress.csv`` (kept, to rewrite the file with a wider header)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.columns: list[str] = []
        self.rows: list[dict[str, Any]] = []

    def keep_up_to(self, step: int) -> None:
        """Read ``progress.csv``'s rows up to env step ``step``, and rewrite it with them."""
        if not self.path.is_file():
            return
        with self.path.open(newline="") as fh:
            reader = csv.DictReader(fh)
            self.columns = list(reader.fieldnames or [])
            self.rows = [row for row in reader if _step_of(row) <= step]
        write_text_atomic(self.path, _csv_text(self.columns, self.rows))

    def append(self, row: dict[str, float]) -> None:
        """One row of ``progress.csv``; a column seen for the first time (an episode that ends
        only later) rewrites the file with the wider header, as SB3's logger does."""
        self.rows.append(row)
        new = [key for key in row if key not in self.columns]
        self.columns += new
        if new or not self.path.is_file():  # the whole file, atomically
            write_text_atomic(self.path, _csv_text(self.columns, self.rows))
            return
        with self.path.open("a", newline="") as fh:
            csv.DictWriter(fh, self.columns, restval="").writerow(row)


def _csv_text(columns: list[str], rows: list[dict[str, Any]]) -> str:
    buffer = io.StringIO(newline="")
    writer = csv.DictWriter(buffer, columns, restval="")
    writer.writeheader()
    writer.writerows(rows)
    return buffer.getvalue()


def _step_of(row: dict[str, str]) -> float:
    """The env step of a ``progress.csv`` row (SB3's and ours: ``time/total_timesteps``)."""
    try:
        return float(row.get("time/total_timesteps") or 0.0)
    except ValueError:
        return 0.0
