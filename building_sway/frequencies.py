"""Natural frequencies along the travel: omega_r(t) of the rope modes and omega_M(t) of the car
(Fig. 2 of the paper), and the time at which a rope mode crosses the sway frequency."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from . import model
from .params import Parameters
from .validation import positive, range_error
from .profile import TravelProfile
from .results import TrajectoryResult

__all__ = ["FrequencyResult", "natural_frequencies", "crossing"]


@dataclass(frozen=True)
class FrequencyResult(TrajectoryResult):
    """Frequencies on a time grid (the result protocol: ``labels`` are the CSV columns
    ``L``, ``omega1_hz`` .. ``omegaN_hz``, ``omegaM_hz``; ``value(label)``).

    Attributes
    ----------
    times : ndarray (n_t,)          time [s]
    length : ndarray (n_t,)         rope length L [m]
    rope_hz : ndarray (n_t, N)      omega_r / (2 pi) [Hz], Eq. (4.18)
    car_hz : ndarray (n_t,)         omega_M / (2 pi) [Hz], from Eq. (2.4)
    params : Parameters
    """

    times: np.ndarray
    length: np.ndarray
    rope_hz: np.ndarray
    car_hz: np.ndarray
    params: Parameters

    @property
    def labels(self) -> tuple[str, ...]:
        """``L``, ``omega1_hz`` .. ``omegaN_hz``, ``omegaM_hz``."""
        return ("L", *(f"omega{r + 1}_hz" for r in range(self.rope_hz.shape[1])), "omegaM_hz")

    def value(self, label: str) -> np.ndarray:
        """The column ``label`` over :attr:`times` (m or Hz)."""
        return self.columns()[self.labels[self.index(label)]]

    def columns(self) -> dict[str, np.ndarray]:
        """CSV columns: time, L, omega1_hz .. omegaN_hz, omegaM_hz."""
        cols = {"time": self.times, "L": self.length}
        for r in range(self.rope_hz.shape[1]):
            cols[f"omega{r + 1}_hz"] = self.rope_hz[:, r]
        cols["omegaM_hz"] = self.car_hz
        return cols


def natural_frequencies(params: Parameters, times: np.ndarray) -> FrequencyResult:
    """omega_r(t) and omega_M(t) in Hz at ``times`` [s] (right-hand limits at switches)."""
    times = np.asarray(times, dtype=float)
    prof = TravelProfile(params.profile)
    L, V, a = prof.evaluate(times)
    rope = model.rope_frequencies(params, L, V, a) / (2 * math.pi)
    car = model.car_frequency(params, L) / (2 * math.pi)
    return FrequencyResult(times, L, rope, car, params)


def crossing(params: Parameters, frequency_hz: float | None = None, *, mode: int = 1,
             t_end: float | None = None) -> tuple[float, float] | None:
    """First time [s] and rope length [m] at which rope mode ``mode`` falls to
    ``frequency_hz`` (default: the sway frequency f0); ``None`` if it never does before
    ``t_end`` (default: the stop time of the profile)."""
    f_target = params.sway.sway_frequency_hz if frequency_hz is None else frequency_hz
    positive("frequency_hz", f_target, "Hz")
    if not 1 <= mode <= params.rope.n_modes:
        raise range_error("mode", mode, "-", f"[1, {params.rope.n_modes}]")
    prof = TravelProfile(params.profile)
    t_stop = prof.stop_time if t_end is None else t_end
    for seg, a_t, b_t in prof.intervals(0.0, t_stop):
        def g(t, seg=seg):
            L, V, a = prof.evaluate_segment(seg, t)
            return float(model.rope_frequencies(params, L, V, a)[..., mode - 1]) \
                / (2 * math.pi) - f_target

        grid = np.linspace(a_t, b_t, 401)
        vals = np.array([g(t) for t in grid])
        sign = np.nonzero(np.sign(vals[:-1]) * np.sign(vals[1:]) <= 0)[0]
        if sign.size:
            i = sign[0]
            t_c = grid[i] if vals[i] == 0 else brentq(g, grid[i], grid[i + 1], xtol=1e-12)
            return float(t_c), float(prof.evaluate_segment(seg, t_c)[0])
    return None
