"""The linear test pair: two first-order lags in a feedback loop, and its exact discrete
co-simulation.

Continuous system (component i = 1, 2; u1 = y2, u2 = y1)::

    x_i' = -a_i x_i + k_i u_i,   y_i = x_i                                          (1)

It is stable iff a1 a2 > k1 k2 (a_i > 0). Co-simulated with communication step h, each
lag integrated exactly with its input held (zero-order hold, the FMUs of
:mod:`building_sway.testing.probe_fmus`)::

    x_i(t + h) = phi_i x_i(t) + gamma_i u_i,  phi_i = exp(-a_i h),
                                              gamma_i = (1 - exp(-a_i h)) k_i / a_i  (2)

the state z_n = [x1, x2](t_n) follows z_{n+1} = M z_n with the amplification matrix

    Jacobi:                    M_J  = [[phi1,         gamma1              ],
                                       [gamma2,       phi2                ]]
    Gauss-Seidel (1, then 2):  M_GS = [[phi1,         gamma1              ],
                                       [gamma2 phi1,  phi2 + gamma1 gamma2]]          (3)

(lag 2 steps with the new x1). The scheme is stable iff the spectral radius rho(M) < 1.
For the oscillatory coupling a1 = a2 = a, k1 = -k2 = k, rho(M_J)^2 = phi^2 + gamma^2
exceeds 1 at large h although the continuous system is stable for every k, while M_GS
has det = phi^2 and stays stable up to gamma = 1 + phi.

:class:`LinearPair` gives M, rho, the exact recursion and the largest stable step; this is
the hook for ``analysis/scheme.py`` to predict divergence thresholds.
:func:`write_pair_system` writes the pair as an SSP file for the master.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..validation import positive, range_error, real
from ..cosim.ssp import (
    ComponentSpec, ConnectionSpec, ConnectorSpec, ParameterValue, SystemDescription, write_ssp,
)

__all__ = ["LinearPair", "write_pair_system", "observed_growth", "PAIR_COMPONENTS"]

#: Component names of the pair in :func:`write_pair_system`.
PAIR_COMPONENTS = ("lag1", "lag2")


@dataclass(frozen=True)
class LinearPair:
    """Parameters of Eq. (1): decay rates a1, a2 [1/s] (> 0) and gains k1, k2 [1/s]."""

    a1: float
    k1: float
    a2: float
    k2: float

    def __post_init__(self):
        for name in ("a1", "a2"):
            positive(name, getattr(self, name), "1/s")
        for name in ("k1", "k2"):
            real(name, getattr(self, name), "1/s")

    @property
    def continuous_matrix(self) -> np.ndarray:
        """A of z' = A z for Eq. (1)."""
        return np.array([[-self.a1, self.k1], [self.k2, -self.a2]])

    @property
    def continuous_stable(self) -> bool:
        """a1 a2 > k1 k2."""
        return self.a1 * self.a2 > self.k1 * self.k2

    def _lag(self, a: float, k: float, h: float) -> tuple[float, float]:
        return math.exp(-a * h), (-math.expm1(-a * h)) * k / a

    def matrix(self, h: float, algorithm: str = "jacobi") -> np.ndarray:
        """Amplification matrix M of Eq. (3) for step h [s]; ``algorithm`` is ``"jacobi"``
        or ``"gauss-seidel"`` (lag 1 steps first)."""
        positive("h", h, "s")
        p1, g1 = self._lag(self.a1, self.k1, h)
        p2, g2 = self._lag(self.a2, self.k2, h)
        if algorithm == "jacobi":
            return np.array([[p1, g1], [g2, p2]])
        if algorithm == "gauss-seidel":
            return np.array([[p1, g1], [g2 * p1, p2 + g1 * g2]])
        raise range_error("algorithm", algorithm, "-", "'jacobi' or 'gauss-seidel'")

    def spectral_radius(self, h: float, algorithm: str = "jacobi") -> float:
        """rho(M) = max |eigenvalue| of :meth:`matrix`."""
        return float(np.max(np.abs(np.linalg.eigvals(self.matrix(h, algorithm)))))

    def recursion(self, z0, h: float, n_steps: int, algorithm: str = "jacobi", *,
                  t_start: float = 0.0) -> np.ndarray:
        """z_0 .. z_n of z_{k+1} = M z_k, shape ``(n_steps + 1, 2)``.

        Evaluated with the floating-point operations of the FMUs (Eq. 2) and the step sizes
        a master on the grid t_k = t_start + k h passes, h_k = t_{k+1} - t_k, so that it
        equals a correct master's result to round-off.
        """
        out = np.empty((n_steps + 1, 2))
        x1, x2 = (float(v) for v in z0)
        out[0] = x1, x2
        a1, k1, a2, k2 = self.a1, self.k1, self.a2, self.k2
        for k in range(n_steps):
            hk = (t_start + (k + 1) * h) - (t_start + k * h)
            p1, e1 = math.exp(-a1 * hk), -math.expm1(-a1 * hk)
            p2, e2 = math.exp(-a2 * hk), -math.expm1(-a2 * hk)
            if algorithm == "jacobi":
                x1, x2 = p1 * x1 + e1 * k1 * x2 / a1, p2 * x2 + e2 * k2 * x1 / a2
            else:
                x1 = p1 * x1 + e1 * k1 * x2 / a1
                x2 = p2 * x2 + e2 * k2 * x1 / a2
            out[k + 1] = x1, x2
        return out

    def coarsest_step_within(self, z0, exact: np.ndarray, out: float, accuracy: float,
                             algorithm: str = "jacobi", *, max_halvings: int = 24,
                             max_steps: int | None = None) -> tuple[float, int]:
        """The coarsest fixed step h = out / 2^j whose co-simulation (:meth:`recursion`)
        is within ``accuracy`` of ``exact`` (shape ``(n_out + 1, 2)``, on the grid of
        ``out``) at every output point; returns ``(h, steps from 0 to the end)``.
        ``ValueError`` if even out / 2^max_halvings is not. With ``max_steps``, the search
        stops at the first step count beyond it: the ``(h, n)`` returned then is a bound,
        the step of that accuracy needs more than ``max_steps`` steps."""
        n_out = len(exact) - 1
        for j in range(max_halvings + 1):
            h, n = out / 2 ** j, n_out * 2 ** j
            if max_steps is not None and n > max_steps:
                return h, n
            if np.max(np.abs(self.recursion(z0, h, n, algorithm)[:: 2 ** j] - exact)) <= accuracy:
                return h, n
        raise ValueError(f"accuracy = {accuracy!r} is invalid: not reached by any fixed step "
                         f"down to out / 2^{max_halvings} = {out / 2 ** max_halvings:.3g} s")

    def largest_stable_step(self, algorithm: str = "jacobi", *, h_max: float = 1e3,
                            rtol: float = 1e-10) -> float:
        """The smallest h > 0 with rho(M(h)) = 1: the scheme is stable for all smaller steps.

        Found by scanning h on a logarithmic grid from 1e-6 / max(a, |k|) to ``h_max`` for the
        first step with rho >= 1, then bisection to relative accuracy ``rtol``. Returns
        ``inf`` if rho < 1 on the whole range (e.g. Gauss-Seidel for weak couplings).
        """
        scale = max(self.a1, self.a2, abs(self.k1), abs(self.k2))
        grid = np.geomspace(1e-6 / scale, h_max, 2000)
        rho = np.array([self.spectral_radius(h, algorithm) for h in grid])
        above = np.nonzero(rho >= 1.0)[0]
        if above.size == 0:
            return math.inf
        j = int(above[0])
        if j == 0:
            return float(grid[0])
        lo, hi = float(grid[j - 1]), float(grid[j])
        while hi - lo > rtol * hi:
            mid = 0.5 * (lo + hi)
            if self.spectral_radius(mid, algorithm) >= 1.0:
                hi = mid
            else:
                lo = mid
        return 0.5 * (lo + hi)


def observed_growth(values, *, skip: int = 0) -> float:
    """Growth factor per step observed in a trajectory: (|z_n| / |z_skip|)^(1 / (n - skip))
    of the Euclidean norms of the rows of ``values`` (shape ``(n + 1, 2)``, e.g. the
    recorded lag1.y, lag2.y). Tends to rho(M) as n grows (the error is O(1/n) when the
    dominant eigenvalues are a complex pair); compare with :meth:`LinearPair.spectral_radius`.
    """
    values = np.asarray(values, dtype=float)
    norms = np.linalg.norm(values, axis=1)
    n = norms.size - 1
    if n <= skip:
        raise range_error("skip", skip, "-", f"[0, {n})")
    return float((norms[n] / norms[skip]) ** (1.0 / (n - skip)))


def write_pair_system(out_path: str | os.PathLike, fmu_path: str | os.PathLike,
                      pair: LinearPair, *, x0=(1.0, 0.0), step: float | None = None,
                      t_end: float | None = None) -> Path:
    """Write the pair as an SSP archive: components ``lag1``, ``lag2`` (one LinearLag or
    Probe FMU, stored once as ``resources/<name>.fmu``), connections lag2.y -> lag1.u and
    lag1.y -> lag2.u, parameters a, k, x0 per component.

    Parameters
    ----------
    out_path : path
        ``.ssp`` file to write.
    fmu_path : path
        A FMU with the variables of :data:`~building_sway.testing.probe_fmus.LINEAR_LAG_VARIABLES`.
    pair : LinearPair
    x0 : (float, float)
        Initial states.
    step, t_end : float, optional
        Default experiment (step as the OSP fixed-step annotation).
    """
    fmu_path = Path(fmu_path)
    source = f"resources/{fmu_path.name}"
    comps = []
    for name, a, k, x in zip(PAIR_COMPONENTS, (pair.a1, pair.a2), (pair.k1, pair.k2), x0):
        comps.append(ComponentSpec(
            name=name, source=source,
            connectors=(ConnectorSpec("u", "input", "Real"), ConnectorSpec("y", "output", "Real")),
            parameters=(ParameterValue("a", "Real", float(a)), ParameterValue("k", "Real", float(k)),
                        ParameterValue("x0", "Real", float(x)))))
    desc = SystemDescription(
        name="linear_pair", system="linear_pair", components=tuple(comps),
        connections=(ConnectionSpec("lag2", "y", "lag1", "u"),
                     ConnectionSpec("lag1", "y", "lag2", "u")),
        stop_time=t_end, step=step,
        description="two first-order lags in a loop (building_sway.testing.linear_pair)")
    return write_ssp(desc, out_path, files={source: fmu_path})
