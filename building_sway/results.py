"""Results: the protocol every result object follows, CSV tables and atomic writes.

The protocol (:class:`LabelledResult`): every result -- deterministic, equivalent
linearization, closure, Monte Carlo, co-simulation -- has ``times`` (n_t,) [s], ``labels``
(the names of its columns: states, or ``"<component>.<variable>"`` outputs) and
``index(label)``. Trajectories (:class:`TrajectoryResult`) give ``value(label)``, the
column over ``times``; statistics (:class:`StatisticsResult`) give ``mean(label)``,
``variance(label)`` and ``std(label)``. An unknown label raises ``KeyError`` listing the
known ones.

An interrupted run never leaves a half-written file that looks complete: every file is
written to a temporary file in the same folder, flushed and fsync'ed, then renamed over
the target (an atomic operation on POSIX file systems).
"""

from __future__ import annotations

import io
import os
import tempfile
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

__all__ = ["LabelledResult", "TrajectoryResult", "StatisticsResult", "atomic_write_bytes",
           "atomic_write_text", "write_csv", "read_csv", "format_csv", "csv_state_order",
           "statistics_columns"]


class LabelledResult:
    """Base of every result: ``times`` [s] and ``labels`` (fields of the dataclass)."""

    times: np.ndarray
    labels: tuple[str, ...]

    def index(self, label: str) -> int:
        """Position of ``label`` in :attr:`labels` (``KeyError`` listing them if absent)."""
        try:
            return self.labels.index(label)
        except ValueError:
            raise KeyError(f"no {label!r} in this result; labels: "
                           f"{', '.join(self.labels)}") from None


class TrajectoryResult(LabelledResult):
    """A result holding one trajectory: ``value(label)`` over :attr:`times`; subclasses
    implement :meth:`value`."""

    def value(self, label: str) -> np.ndarray:
        """The column ``label`` over :attr:`times`, shape (n_t,)."""
        raise NotImplementedError


class StatisticsResult(LabelledResult):
    """A result holding statistics per time: ``means`` and ``variances`` arrays (n_t, n)
    unless a subclass overrides :meth:`mean` / :meth:`variance`."""

    def mean(self, label: str) -> np.ndarray:
        """E[label](t), shape (n_t,)."""
        return self.means[:, self.index(label)]

    def variance(self, label: str) -> np.ndarray:
        """Var[label](t), shape (n_t,)."""
        return self.variances[:, self.index(label)]

    def std(self, label: str) -> np.ndarray:
        """Standard deviation of ``label``, shape (n_t,)."""
        return np.sqrt(np.maximum(self.variance(label), 0.0))


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temporary file, fsync, rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    try:  # make the rename itself durable
        dfd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)
    except OSError:  # pragma: no cover - some file systems refuse directory fsync
        pass
    return path


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def format_csv(columns: Mapping[str, Sequence[float]]) -> str:
    """CSV text: one header row of column names, then rows at full double precision.

    Columns of other dtypes keep their values: integers as integers, booleans as 1 / 0,
    strings quoted where CSV needs it, bytes as hexadecimal text.
    """
    names = list(columns)
    if not names:
        raise ValueError("no columns to write")
    arrays = [np.asarray(columns[n]).reshape(-1) for n in names]
    buf = io.StringIO()
    if all(a.dtype.kind == "f" and a.dtype.itemsize == 8 or a.dtype.kind in "iu"
           and a.dtype.itemsize <= 4 for a in arrays):
        data = np.column_stack([a.astype(float) for a in arrays])
        buf.write(",".join(names) + "\n")
        np.savetxt(buf, data, delimiter=",", fmt="%.17g")
        return buf.getvalue()
    import csv

    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(names)
    cells = [[_cell(v) for v in a] for a in arrays]
    writer.writerows(zip(*cells))
    return buf.getvalue()


def _cell(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "1" if v else "0"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, np.float32):
        return "%.9g" % float(v)  # enough digits to give the same float32 back
    if isinstance(v, (float, np.floating)):
        return "%.17g" % float(v)
    if isinstance(v, (bytes, bytearray)):
        return bytes(v).hex()
    return "" if v is None else str(v)


def write_csv(path: str | os.PathLike, columns: Mapping[str, Sequence[float]]) -> Path:
    """Write ``columns`` (``{name: 1-D array}``, equal lengths) as CSV, atomically."""
    lengths = {len(np.asarray(v).reshape(-1)) for v in columns.values()}
    if len(lengths) > 1:
        raise ValueError(f"columns have different lengths: {sorted(lengths)}")
    return atomic_write_text(path, format_csv(columns))


def read_csv(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Read a CSV written by :func:`write_csv` into ``{name: array}``."""
    path = Path(path)
    with path.open() as fh:
        header = fh.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {name: data[:, i] for i, name in enumerate(header)}


def csv_state_order(labels) -> list[str]:
    """State labels in the CSV order: q1, q1_dot, q2, q2_dot, ..., then the rest as given."""
    labels = list(labels)
    modes = [s for s in labels if s.startswith("q") and not s.endswith("_dot")]
    out = []
    for q in modes:
        out.append(q)
        if f"{q}_dot" in labels:
            out.append(f"{q}_dot")
    return out + [s for s in labels if s not in out]


def statistics_columns(times, labels, mean, var, se_mean=None, se_var=None
                       ) -> dict[str, np.ndarray]:
    """CSV columns of per-time statistics: ``time``, then ``mean_<s>``, ``var_<s>`` (and
    ``se_mean_<s>``, ``se_var_<s>`` when given) for each state in :func:`csv_state_order`.

    ``mean``, ``var`` (and the standard errors): arrays (n_times, n_states) in ``labels`` order.
    """
    labels = list(labels)
    cols = {"time": np.asarray(times)}
    for s in csv_state_order(labels):
        k = labels.index(s)
        cols[f"mean_{s}"] = np.asarray(mean)[:, k]
        cols[f"var_{s}"] = np.asarray(var)[:, k]
        if se_mean is not None:
            cols[f"se_mean_{s}"] = np.asarray(se_mean)[:, k]
        if se_var is not None:
            cols[f"se_var_{s}"] = np.asarray(se_var)[:, k]
    return cols
