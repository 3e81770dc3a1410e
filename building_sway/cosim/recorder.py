"""Recording chosen outputs of a co-simulation, separate from stepping.

The master hands the recorder the communication time and the vector of output values it
read anyway; the recorder picks its columns (a precomputed index array) into a
preallocated table. :meth:`Recorder.table` returns a numpy structured array with the
fields ``time`` and ``<component>.<variable>``; :meth:`Recorder.columns` the same as a
dict for :func:`building_sway.results.write_csv` (atomic CSV).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Sequence

import numpy as np

from ..results import write_csv

__all__ = ["Recorder"]


class Recorder:
    """Rows of (time, chosen outputs), preallocated.

    Parameters
    ----------
    names : sequence of str
        Column names ``"<component>.<variable>"``.
    source_index : sequence of int
        For each column, its index in the value vector passed to :meth:`record`.
    capacity : int
        Rows to preallocate (grows by doubling if exceeded).
    """

    def __init__(self, names: Sequence[str], source_index: Sequence[int], capacity: int):
        if len(names) != len(source_index):
            raise ValueError("names and source_index differ in length")
        self.names = tuple(names)
        index = np.asarray(source_index, dtype=np.intp)
        if index.size and np.all(np.diff(index) == 1):  # a slice copies faster
            self._index = slice(int(index[0]), int(index[-1]) + 1)
        else:
            self._index = index
        self._rows = np.empty((max(int(capacity), 1), len(self.names) + 1))
        self._n = 0

    def record(self, time: float, values: np.ndarray) -> None:
        """Append the row (time, values[source_index])."""
        n = self._n
        if n == self._rows.shape[0]:
            self._rows = np.concatenate([self._rows, np.empty_like(self._rows)])
        row = self._rows[n]
        row[0] = time
        row[1:] = values[self._index]
        self._n = n + 1

    def clear(self) -> None:
        """Forget all rows (keeps the allocation)."""
        self._n = 0

    def __len__(self) -> int:
        return self._n

    @property
    def last_time(self) -> float:
        """Time of the last row [s] (NaN when there is none)."""
        return float(self._rows[self._n - 1, 0]) if self._n else math.nan

    @property
    def array(self) -> np.ndarray:
        """The rows as a plain ``(n_rows, 1 + n_columns)`` float array (a copy)."""
        return self._rows[:self._n].copy()

    def table(self) -> np.ndarray:
        """The rows as a structured array with fields ``time`` and the column names."""
        dtype = np.dtype([("time", "f8")] + [(name, "f8") for name in self.names])
        rows = np.ascontiguousarray(self._rows[:self._n])
        return rows.view(dtype).reshape(-1).copy()

    def columns(self) -> dict[str, np.ndarray]:
        """``{"time": ..., "<component>.<variable>": ...}`` (copies)."""
        rows = self._rows[:self._n]
        cols = {"time": rows[:, 0].copy()}
        for j, name in enumerate(self.names, start=1):
            cols[name] = rows[:, j].copy()
        return cols

    def to_csv(self, path: str | os.PathLike) -> Path:
        """Write the columns as CSV (header ``time,<component>.<variable>,...``), atomically."""
        return write_csv(path, self.columns())
