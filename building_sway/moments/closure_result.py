"""The result of a moment closure and its consistency checks.

:class:`ClosureResult` is a :class:`building_sway.moments.linearization.MomentResult` (same ``times``,
``labels``, ``means``, ``covariances``, ``mean()``, ``variance()``, ... so the CLI and the
report treat every method alike) that also carries the central moments of orders 2..K in the
closure's own coordinates.

Checks (:func:`check_moments`), all on state scales s_k (the peak RMS of each state): a
variance or covariance is measured against FLOOR_REL s_k s_l, below which it is integration
noise; a symmetric moment matrix A is scaled by S = diag(1 / sqrt(max(A_ii, floor_i))) and
its smallest eigenvalue compared with -PSD_TOLERANCE.

* covariance (in the closure's and in the model's coordinates): not positive semi-definite,
  a negative variance, or a non-finite entry -> ``success = False`` ("closure unstable at
  t = ...");
* closure of order >= 4: the moment matrix E[m m^T] of m = [1, Z_i, Z_i Z_j] (built from the
  central moments of order <= 4) must be positive semi-definite for the moments to belong to
  any distribution; a violation is reported (``unrealizable_time``, a warning in the
  message) without failing the run.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from .linearization import MomentResult

__all__ = ["ClosureResult", "FLOOR_REL", "PSD_TOLERANCE", "first_covariance_failure",
           "moment_matrices", "realizability"]

#: Variances below FLOOR_REL s_k^2 (and fourth moments below FLOOR_REL s^(2 alpha)) are scaled
#: as if they were that large: at 1e-2 of the squared peak RMS a moment is noise-dominated
#: when the integration error is ~1e-6 of the scale.
FLOOR_REL = 1e-2
#: Smallest scaled eigenvalue accepted (integration noise is ~1e-6 relative; a breaking
#: closure goes to -1e-2 and beyond within a fraction of a second).
PSD_TOLERANCE = 1e-4


@dataclass(frozen=True)
class ClosureResult(MomentResult):
    """Moments of a cumulant-neglect closure.

    The fields of :class:`~building_sway.moments.linearization.MomentResult` (``means`` and
    ``covariances`` in the model's coordinates; ``method`` is the closure, e.g.
    ``"cumulant4"``, ``route`` and ``B`` are None), and:

    Attributes
    ----------
    order : int
        Closure order K.
    coordinates : str
        ``"original"`` (the state (3.5)) or ``"quasi_static"`` (:mod:`building_sway.moments.car_frame`).
    moment_labels : tuple of str
        Labels of the closure's coordinates (equal to ``labels`` for "original").
    monomials : tuple of tuple of int
        Central moments carried, orders 2..K, as sorted tuples of indices into
        ``moment_labels``: (0, 0, 2) is E[Z_q^2 Z_2].
    central_moments : ndarray (n_t, len(monomials))
        Their values (SI: products of the units of the states).
    closure_means : ndarray (n_t, n)
        Means in the closure's coordinates.
    scales : ndarray (n,)
        State scales s_k (units of the closure's states) of the tolerances and checks.
    unrealizable_time : float or None
        First output time [s] at which the fourth-order moments belong to no distribution
        (order >= 4); None if never.
    min_moment_eigenvalue : float
        Smallest scaled eigenvalue of E[m m^T] over the run (nan for order < 4).
    """

    order: int = 4
    coordinates: str = "original"
    moment_labels: tuple = ()
    monomials: tuple = ()
    central_moments: np.ndarray | None = None
    closure_means: np.ndarray | None = None
    scales: np.ndarray | None = None
    unrealizable_time: float | None = None
    min_moment_eigenvalue: float = math.nan

    @functools.cached_property
    def _mono_index(self) -> dict:
        return {m: k for k, m in enumerate(self.monomials)}

    def central_moment(self, *labels: str) -> np.ndarray:
        """E[Z_a Z_b ...](t) for labels of :attr:`moment_labels` (2..K of them)."""
        names = tuple(self.moment_labels)
        try:
            mono = tuple(sorted(names.index(lab) for lab in labels))
        except ValueError:
            raise KeyError(f"labels {labels!r} not all in the closure's coordinates "
                           f"{', '.join(names)}") from None
        if len(mono) == 1:
            return np.zeros(self.times.shape)
        try:
            return self.central_moments[:, self._mono_index[mono]]
        except KeyError:
            raise KeyError(f"no central moment of order {len(mono)} in a closure of order "
                           f"{self.order}") from None

    def skewness(self, label: str) -> np.ndarray:
        """E[Z^3] / E[Z^2]^(3/2) of a closure coordinate (nan where the variance is <= 0)."""
        v = self.central_moment(label, label)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(v > 0, self.central_moment(label, label, label) / v ** 1.5, np.nan)

    def excess_kurtosis(self, label: str) -> np.ndarray:
        """E[Z^4] / E[Z^2]^2 - 3 of a closure coordinate (order >= 4)."""
        v = self.central_moment(label, label)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(v > 0, self.central_moment(*(label,) * 4) / v ** 2 - 3.0, np.nan)


def _scaled_min_eigenvalues(mats: np.ndarray, floors: np.ndarray) -> np.ndarray:
    """Smallest eigenvalue of S A S per time, S = diag(1 / sqrt(max(A_ii, floor_i)))."""
    diag = np.diagonal(mats, axis1=1, axis2=2)
    s = 1.0 / np.sqrt(np.maximum(diag, floors))
    return np.linalg.eigvalsh(mats * s[:, :, None] * s[:, None, :])[:, 0]


def first_covariance_failure(times, covs, scales, labels) -> str | None:
    """The first time at which ``covs`` is non-finite, has a negative variance or is not
    positive semi-definite beyond the tolerances (module doc), as a message; else None."""
    floor = FLOOR_REL * np.asarray(scales) ** 2
    finite = np.all(np.isfinite(covs), axis=(1, 2))
    var = np.diagonal(covs, axis1=1, axis2=2)
    bad_var = np.any(var < -PSD_TOLERANCE * floor, axis=1)
    min_eig = _scaled_min_eigenvalues(np.where(finite[:, None, None], covs, 0.0), floor)
    bad = ~finite | bad_var | (min_eig < -PSD_TOLERANCE)
    if not np.any(bad):
        return None
    k = int(np.argmax(bad))
    if not finite[k]:
        why = "non-finite moments"
    elif bad_var[k]:
        i = int(np.argmin(var[k] / floor))
        why = f"negative variance of {labels[i]} ({var[k, i]:.3g})"
    else:
        why = f"covariance not positive semi-definite (scaled eigenvalue {min_eig[k]:.3g})"
    return f"t = {times[k]:.6g} s: {why}"


def moment_matrices(n: int, index: dict, z_out: np.ndarray) -> np.ndarray:
    """E[m m^T], m = [1, Z_i, Z_i Z_j (i <= j)], per output row of z = [mu, moments].

    ``index`` maps a sorted multiset of order 2..4 to its column in ``z_out``.
    """
    basis = [()] + [(i,) for i in range(n)] + [(i, j) for i in range(n) for j in range(i, n)]
    k = len(basis)
    H = np.zeros((z_out.shape[0], k, k))
    for a in range(k):
        for b in range(a, k):
            mono = tuple(sorted(basis[a] + basis[b]))
            if len(mono) == 0:
                col = 1.0
            elif len(mono) == 1:
                col = 0.0
            else:
                col = z_out[:, index[mono]]
            H[:, a, b] = col
            H[:, b, a] = col
    return H


def realizability(times, n: int, index: dict, z_out: np.ndarray, scales
                  ) -> tuple[float | None, float]:
    """(first time the scaled E[m m^T] has an eigenvalue below -PSD_TOLERANCE or None, the
    smallest scaled eigenvalue over the run)."""
    H = moment_matrices(n, index, z_out)
    s = np.asarray(scales)
    sb = np.concatenate([[1.0], s, [s[i] * s[j] for i in range(n) for j in range(i, n)]])
    floor = FLOOR_REL * sb ** 2
    floor[0] = 1.0
    eig = _scaled_min_eigenvalues(H, floor)
    bad = eig < -PSD_TOLERANCE
    first = float(times[int(np.argmax(bad))]) if np.any(bad) else None
    return first, float(np.min(eig))
