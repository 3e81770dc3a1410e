"""Linear stability check for users: frozen-time poles of the equivalent-linearized system
B(t) (Eq. 4.17) and of the deterministic linearization around the harmonic response
(Jacobian of the model core along the trajectory), with the intervals where a pole has a
non-negative real part or a mechanical mode's damping drops below a threshold."""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Callable, Mapping, Sequence

import numpy as np

from building_sway import model
from building_sway.deterministic import solve_deterministic
from building_sway.errors import ParameterError
from building_sway.moments.linearization import equivalent_linearization
from building_sway.params import Parameters
from building_sway.validation import real
from building_sway.profile import TravelProfile
from building_sway.validation import output_grid

from .linear import FrozenPoles, frozen_poles, unstable_intervals

__all__ = ["SystemCheck", "StabilityReport", "el_poles", "deterministic_poles",
           "check_stability", "stability_sweep"]


def el_poles(params: Parameters, times: np.ndarray, *, coefficient_hook=None) -> FrozenPoles:
    """Frozen-time poles of the EL matrix B(t) along the EL solution (Eq. 4.17)."""
    kw = dict(coefficient_hook=coefficient_hook, integrator="scipy") if coefficient_hook else {}
    res = equivalent_linearization(params, times=times, return_B=True, **kw)
    if not res.success:
        raise RuntimeError(f"equivalent linearization failed: {res.message}")
    return frozen_poles(res.times, res.B, res.labels)


def deterministic_poles(params: Parameters, times: np.ndarray, *,
                        coefficient_hook: Callable | None = None) -> FrozenPoles:
    """Frozen-time poles of d f / d x (model.mechanical_jacobian) along the harmonic response."""
    det = solve_deterministic(params, times=times, coefficient_hook=coefficient_hook)
    if not det.success:
        raise RuntimeError(f"deterministic solution failed: {det.message}")
    prof = TravelProfile(params.profile)
    coef = model.coefficients(params, *prof.evaluate(det.times))
    if coefficient_hook is not None:
        coef = np.array([coefficient_hook(t, c) for t, c in zip(det.times, coef)])
    sw = params.sway
    u = np.stack(model.harmonic_sway(sw.sway_amplitude, sw.omega0, sw.sway_phase,
                                     det.times)[:3], axis=-1)
    jx, _ = model.mechanical_jacobian(det.states, u, coef)
    return frozen_poles(det.times, jx, det.labels)


@dataclass(frozen=True)
class SystemCheck:
    """The check of one linear system along the run."""

    name: str
    poles: FrozenPoles
    lengths: np.ndarray
    min_damping: float
    unstable: list[tuple[float, float]]  # intervals [s] with a pole Re >= 0
    underdamped: list[tuple[float, float]]  # intervals [s] with mechanical damping < threshold
    worst_damping: tuple[float, float, float, str]  # (zeta, t [s], L [m], curve)
    worst_margin: tuple[float, float, float]  # (margin [1/s], t [s], L [m])

    @property
    def passed(self) -> bool:
        return not self.unstable and not self.underdamped


def _check(name, poles: FrozenPoles, lengths, min_damping) -> SystemCheck:
    mech = np.concatenate([poles.select("rope"), poles.select("car")])
    zeta = poles.zeta[:, mech]
    unstable = unstable_intervals(poles.times, poles.poles.real.max(axis=1) >= 0.0)
    under = unstable_intervals(poles.times, zeta.min(axis=1) < min_damping)
    i, k = np.unravel_index(np.argmin(zeta), zeta.shape)
    j = int(np.argmin(poles.margin))
    return SystemCheck(name, poles, lengths, min_damping, unstable, under,
                       (float(zeta[i, k]), float(poles.times[i]), float(lengths[i]),
                        poles.names[mech[k]]),
                       (float(poles.margin[j]), float(poles.times[j]), float(lengths[j])))


@dataclass(frozen=True)
class StabilityReport:
    """Result of :func:`check_stability` for the EL and the deterministic linearization."""

    checks: list[SystemCheck]
    params: Parameters

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)

    def columns(self) -> dict[str, np.ndarray]:
        """CSV columns: time, L, then per system and curve re, im, wn_hz, zeta; margin."""
        c0 = self.checks[0]
        cols = {"time": c0.poles.times, "L": c0.lengths}
        for c in self.checks:
            cols.update(c.poles.columns(prefix=f"{c.name}_"))
        return cols

    def summary(self) -> str:
        """A short text summary (what passed, where the minimum damping occurs)."""
        lines = []
        for c in self.checks:
            z, t, L, curve = c.worst_damping
            z += 0.0  # print -0 as 0
            m, tm, lm = c.worst_margin
            lines.append(f"{c.name}: {'PASS' if c.passed else 'FAIL'}; minimum damping ratio of "
                         f"the rope/car modes {z:.4g} ({curve}) at t = {t:.2f} s, L = {L:.1f} m; "
                         f"smallest stability margin {m:.4g} 1/s at t = {tm:.2f} s, L = {lm:.1f} m")
            for (a, b) in c.unstable:
                la, lb = np.interp([a, b], c.poles.times, c.lengths)
                lines.append(f"  unstable (a pole with Re >= 0) for t in [{a:.2f}, {b:.2f}] s, "
                             f"L in [{la:.1f}, {lb:.1f}] m")
            for (a, b) in c.underdamped:
                la, lb = np.interp([a, b], c.poles.times, c.lengths)
                lines.append(f"  damping below {c.min_damping:g} for t in [{a:.2f}, {b:.2f}] s, "
                             f"L in [{la:.1f}, {lb:.1f}] m")
        return "\n".join(lines)


def check_stability(params: Parameters, *, t_end: float = 60.0, dt: float = 0.25,
                    min_damping: float = 0.01, systems: Sequence[str] = ("el", "det"),
                    coefficient_hook: Callable | None = None) -> StabilityReport:
    """Frozen-time stability of the EL system and of the deterministic linearization.

    Parameters
    ----------
    t_end, dt : float
        Run length and analysis interval [s].
    min_damping : float
        Threshold on the damping ratio of the rope and car modes (the filter poles model the
        excitation and are only checked for Re < 0).
    systems : 'el' and/or 'det'
    coefficient_hook : callable, optional
        ``hook(t, coef) -> coef`` applied to the model coefficients at time ``t`` [s]
        (studies, tests).
    """
    real("min_damping", min_damping, lo=0.0, hi=1.0, lo_closed=True)
    if not systems or any(s not in ("el", "det") for s in systems):
        raise ParameterError(f"systems = {list(systems)!r}; choose from 'el', 'det'")
    times = output_grid(t_end, dt)
    lengths = TravelProfile(params.profile).length(times)
    checks = []
    if "el" in systems:
        checks.append(_check("el", el_poles(params, times, coefficient_hook=coefficient_hook),
                             lengths, min_damping))
    if "det" in systems:
        checks.append(_check("det", deterministic_poles(params, times,
                                                        coefficient_hook=coefficient_hook),
                             lengths, min_damping))
    return StabilityReport(checks, params)


def stability_sweep(params: Parameters, grid: Mapping[str, Sequence[float]], *,
                    t_end: float = 60.0, dt: float = 0.5, system: str = "el"
                    ) -> list[dict[str, float]]:
    """Minimum stability margin and damping over the run at every point of a parameter grid.

    ``grid`` maps parameter names (or paper symbols) to values, e.g.
    ``{"V": [2, 3.5, 5], "zeta_r": [0.01, 0.03]}``. Returns one row per point with the
    parameter values, ``min_margin`` [1/s], ``min_damping`` and their times [s].
    """
    names = list(grid)
    rows = []
    for values in itertools.product(*(grid[n] for n in names)):
        p = params.replace(**dict(zip(names, values)))
        c = check_stability(p, t_end=t_end, dt=dt, min_damping=0.0, systems=(system,)).checks[0]
        rows.append({**dict(zip(names, values)), "min_margin": c.worst_margin[0],
                     "t_min_margin": c.worst_margin[1], "min_damping": c.worst_damping[0],
                     "t_min_damping": c.worst_damping[1]})
    return rows
