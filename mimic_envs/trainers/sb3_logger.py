"""The logger of ``sb3-ppo``: SB3's TensorBoard and CSV outputs, made stable and resumable.

SB3 orders new ``progress.csv`` columns by a set difference (the string hash seed decides),
opens TensorBoard without a ``purge_step`` and restarts its ``time/*`` counters with each
``learn()``; a resumed run here continues all three.
"""

from __future__ import annotations

import contextlib
import csv
from pathlib import Path
from typing import Any

from mimic_envs.trainers.run_folder import PROGRESS_CSV


class SortedKeys(list):
    """SB3 ``CSVOutputFormat.keys`` whose ``extend`` appends the new keys sorted: SB3 passes
    them as a set difference, whose order follows the string hash seed, so two runs of the
    same seed would write ``progress.csv``'s columns in different orders."""

    def extend(self, keys: Any) -> None:
        super().extend(sorted(keys))


CONTINUED = ("time/iterations", "time/time_elapsed")
"""SB3's counters that restart with each ``learn()``: a resumed run adds the earlier run's."""


def sb3_logger(
    folder: Path, resumed_from: int = 0, earlier_rows: list[dict[str, str]] | None = None
) -> Any:
    """SB3's TensorBoard and CSV logger in ``folder`` (``configure(folder, ["tensorboard",
    "csv"])``), the CSV columns in a stable order (:class:`SortedKeys`).

    A resumed run (``resumed_from`` env steps trained; ``earlier_rows``: ``progress.csv``'s
    rows kept up to there): TensorBoard hides the events the earlier run logged past
    ``resumed_from`` (``purge_step``, as the torch trainers' writer), and
    :data:`CONTINUED` count on from the last earlier row.
    """
    from stable_baselines3.common.logger import (
        CSVOutputFormat,
        Logger,
        TensorBoardOutputFormat,
    )
    from torch.utils.tensorboard import SummaryWriter

    class PurgingTensorBoard(TensorBoardOutputFormat):
        """SB3's TensorBoard output, whose own ``__init__`` opens the writer without a
        ``purge_step``."""

        def __init__(self, log_dir: str, purge_step: int | None) -> None:
            self.writer = SummaryWriter(log_dir=log_dir, purge_step=purge_step)
            self._is_closed = False

    offsets = counter_offsets(earlier_rows[-1]) if earlier_rows else {}

    class ContinuedLogger(Logger):
        """SB3's logger adding the earlier run's :data:`CONTINUED` counts to the new ones."""

        def record(self, key: str, value: Any, exclude: Any = None) -> None:
            super().record(key, value + offsets[key] if key in offsets else value, exclude)

    folder.mkdir(parents=True, exist_ok=True)
    progress = CSVOutputFormat(str(folder / PROGRESS_CSV))
    progress.keys = SortedKeys()
    tensorboard = PurgingTensorBoard(str(folder), resumed_from + 1 if resumed_from else None)
    return ContinuedLogger(str(folder), [tensorboard, progress])


def counter_offsets(row: dict[str, str]) -> dict[str, int]:
    """The :data:`CONTINUED` values of a ``progress.csv`` row (those it has, as numbers)."""
    out = {}
    for key in CONTINUED:
        with contextlib.suppress(KeyError, TypeError, ValueError):
            out[key] = int(float(row[key]))
    return out


def continue_csv(logger: Any, columns: list[str], rows: list[dict[str, str]]) -> None:
    """Start SB3's ``progress.csv`` (which it opens empty) with a resumed run's earlier rows."""
    from stable_baselines3.common.logger import CSVOutputFormat

    if not columns:
        return
    for fmt in logger.output_formats:
        if isinstance(fmt, CSVOutputFormat):
            # SB3 extends this header and pads these lines when new keys come (as it does
            # its own rows): one "\n" per line, values as written
            writer = csv.DictWriter(fmt.file, columns, restval="", lineterminator="\n")
            writer.writeheader()
            writer.writerows(rows)
            fmt.file.flush()
            fmt.keys = SortedKeys(columns)
