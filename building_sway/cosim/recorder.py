"""Recording chosen outputs of a co-simulation, separate from stepping.

The master hands the recorder the communication time, the vector ``Y`` of 64-bit float
outputs it read anyway and the typed values of the other outputs; the recorder picks its
columns (a precomputed index array for the floats) into a preallocated table.
:meth:`Recorder.table` returns a numpy structured array with the field ``time`` and one
field per column, of the column's dtype (``f8``, ``f4``, ``i1`` .. ``u8``, ``?`` for
booleans, objects for strings and bytes); :meth:`Recorder.columns` the same as a dict for
:func:`building_sway.results.write_csv` (atomic CSV).

A column is a scalar output ``"<component>.<variable>"`` or one element of an array output
(``"<component>.<variable>[i]"``).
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
        Names of the 64-bit float columns.
    source_index : sequence of int
        For each of them, its index in the value vector passed to :meth:`record`.
    capacity : int
        Rows to preallocate (grows by doubling if exceeded).
    typed : sequence of (name, dtype, key, element), optional
        Columns of other types: the column name, its numpy dtype, the key of its value in
        ``typed_source`` and the element index of an array value (None for a scalar).
    typed_source : mapping, optional
        Where :meth:`record` finds the current typed values (the coupler's).
    order : sequence of str, optional
        Column order of the table (default: the float columns, then the typed ones).
    """

    def __init__(self, names: Sequence[str], source_index: Sequence[int], capacity: int,
                 typed: Sequence[tuple] = (), order: Sequence[str] | None = None,
                 typed_source=None):
        if len(names) != len(source_index):
            raise ValueError("names and source_index differ in length")
        self.float_names = tuple(names)
        index = np.asarray(source_index, dtype=np.intp)
        if index.size and np.all(np.diff(index) == 1):  # a slice copies faster
            self._index = slice(int(index[0]), int(index[-1]) + 1)
        else:
            self._index = index
        self._rows = np.empty((max(int(capacity), 1), len(self.float_names) + 1))
        self._n = 0
        self._typed = tuple(typed)
        self._typed_rows: list[tuple] = []
        self._source = typed_source if typed_source is not None else {}
        self.names = tuple(order) if order is not None else (
            self.float_names + tuple(t[0] for t in self._typed))

    def record(self, time: float, values: np.ndarray, typed=None) -> None:
        """Append the row (time, values[source_index], the typed values: those of
        ``typed`` if given, else the current ones of ``typed_source``)."""
        n = self._n
        if n == self._rows.shape[0]:
            self._rows = np.concatenate([self._rows, np.empty_like(self._rows)])
        row = self._rows[n]
        row[0] = time
        row[1:] = values[self._index]
        self._n = n + 1
        if self._typed:
            if typed is None:
                typed = self._source
            self._typed_rows.append(tuple(
                typed[key] if element is None else typed[key][element]
                for _, _, key, element in self._typed))

    def clear(self) -> None:
        """Forget all rows (keeps the allocation)."""
        self._n = 0
        self._typed_rows.clear()

    def __len__(self) -> int:
        return self._n

    @property
    def last_time(self) -> float:
        """Time of the last row [s] (NaN when there is none)."""
        return float(self._rows[self._n - 1, 0]) if self._n else math.nan

    @property
    def array(self) -> np.ndarray:
        """The float columns as a plain ``(n_rows, 1 + n_columns)`` array (a copy)."""
        return self._rows[:self._n].copy()

    def table(self) -> np.ndarray:
        """The rows as a structured array with fields ``time`` and the column names."""
        if not self._typed:
            dtype = np.dtype([("time", "f8")] + [(name, "f8") for name in self.float_names])
            rows = np.ascontiguousarray(self._rows[:self._n])
            out = rows.view(dtype).reshape(-1).copy()
            return out if self.names == self.float_names else out[["time", *self.names]]
        cols = self.columns()
        dtypes = {name: "f8" for name in self.float_names}
        dtypes.update({name: dt for name, dt, _, _ in self._typed})
        dtype = np.dtype([("time", "f8")] + [(n, dtypes[n]) for n in self.names])
        out = np.empty(self._n, dtype=dtype)
        for name, col in cols.items():
            out[name] = col
        return out

    def columns(self) -> dict[str, np.ndarray]:
        """``{"time": ..., column: ...}`` in :attr:`names` order (copies, right dtypes)."""
        rows = self._rows[:self._n]
        by_name = {name: rows[:, j].copy() for j, name in enumerate(self.float_names, start=1)}
        for k, (name, dtype, _, _) in enumerate(self._typed):
            col = np.empty(self._n, dtype=dtype)
            for i, r in enumerate(self._typed_rows[:self._n]):
                col[i] = r[k]
            by_name[name] = col
        return {"time": rows[:, 0].copy(), **{n: by_name[n] for n in self.names}}

    def to_csv(self, path: str | os.PathLike) -> Path:
        """Write the columns as CSV (header ``time,<component>.<variable>,...``), atomically."""
        return write_csv(path, self.columns())
