"""`CycleRows`: the reference rows of an episode's cycles, moved into each cycle, in one table.

A cyclic reference continues cycle after cycle, each one moved by the reference's root offset
(:meth:`~mimic_envs.references.Reference.cycle_transforms`). The fused step reads a robot's
rows (now, goal, lookahead) in one gather from a table that holds every row of the cycles an
episode reaches (:meth:`~.reference_track.ReferenceTrack.row_table`), built once when first
read. Robots past it (``playback_step()`` or ``step()`` past the episode's end, or an episode
longer than :data:`MAX_TABLE_BYTES` holds) get their rows computed for their own cycle
(:meth:`CycleRows.fill_past`): the same numbers, at a few times the cost of the gather, and the
memory stays that of the table however long a robot plays.
"""

from __future__ import annotations

import numpy as np

from mimic_envs.envs.reference_track import ReferenceTrack

MAX_TABLE_BYTES = 32 * 2**20
"""Most bytes of the row table (1370 cycles of the built-in go2 trot, 685 s at 50 Hz); the
cycles past it are computed as robots reach them."""

Moves = tuple[np.ndarray, np.ndarray, np.ndarray]
"""Cycle moves as :meth:`ReferenceTrack.world_moved` takes them: ``Rz^T`` (R, 3, 3),
``Lz^T`` (R, 4, 4) and the shift (R, 3)."""


class CycleRows:
    """The rows of the cycles ``0 .. num_cycles - 1`` of one reference, looked up by cycle.

    Args:
        track: the reference at control rate.
        episode_steps: control steps of an episode (sets how many cycles the table holds).

    Attributes:
        invariant, invariant_columns: :meth:`ReferenceTrack.invariant_table`.
        columns: the parts of a row of :attr:`table` (:meth:`ReferenceTrack.moved_rows`).
        width: columns of a row of :attr:`table`.
    """

    def __init__(self, track: ReferenceTrack, episode_steps: int) -> None:
        self.track = track
        self.invariant, self.invariant_columns = track.invariant_table()
        _, shift, rz_t, lz_t = track.moves_of_cycles(np.zeros(1, dtype=np.intp))
        row, self.columns = track.moved_rows(self.invariant, np.zeros((1, 1), np.intp),
                                             rz_t, lz_t, shift)  # fmt: skip
        self.width = row.shape[-1]
        self._table: np.ndarray | None = None
        self.num_cycles = 0
        self.resize(episode_steps)

    def resize(self, episode_steps: int) -> None:
        """Hold the cycles of an episode of ``episode_steps`` control steps (at most
        :data:`MAX_TABLE_BYTES`); the table is built when next read."""
        tr = self.track
        wanted = episode_steps // tr.num_steps + 2 if tr.cyclic else 1
        fits = max(2, MAX_TABLE_BYTES // (8 * tr.num_rows * self.width))
        count = min(wanted, fits)
        if count == self.num_cycles:
            return
        self.num_cycles = count
        self._moves = tr.cycle_moves(count)  # yaw, shift, Rz^T, Lz^T by cycle
        self._table = None

    @property
    def table(self) -> np.ndarray:
        """(num_cycles * num_rows, width): row ``cycle * num_rows + index``."""
        if self._table is None:
            self._table = self.track.row_table(self.invariant, self._moves)[0]
        return self._table

    def release(self) -> None:
        """Drop the table (a closed env's; it is built again if read)."""
        self._table = None

    def moves_of(self, cycles: np.ndarray) -> Moves:
        """The moves from cycle 0 into cycles ``cycles`` (R,), any integers."""
        moves = self._moves
        if cycles.size and (cycles.min() < 0 or cycles.max() >= self.num_cycles):
            moves = self.track.moves_of_cycles(cycles)
            return moves[2], moves[3], moves[1]
        _, shift, rz_t, lz_t = moves
        return rz_t[cycles], lz_t[cycles], shift[cycles]

    def fill_past(
        self, cycle: np.ndarray, index: np.ndarray, ahead: np.ndarray, out: np.ndarray
    ) -> None:
        """Write the rows ``index + ahead`` (R, K) of robots in cycles past the table into
        ``out`` (R, K, width), each moved into its own cycle (others are left as they are)."""
        far = np.flatnonzero(cycle >= self.num_cycles)
        if far.size:
            rows = index[far, None] + ahead
            out[far] = self.track.moved_rows(self.invariant, rows, *self.moves_of(cycle[far]))[0]
