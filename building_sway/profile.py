"""The travel profile of the car: rope length L(t), speed V(t) = L'(t), acceleration a(t) = L''(t).

MODEL.md §3 fixes the paper's case: start at rest at L0 = 7.5 m, accelerate at
1.0 m/s^2 to 3.5 m/s, cruise, decelerate at 1.0 m/s^2 to stop at L_end = 207.5 m.
The profile is piecewise polynomial (exact, no interpolation). The acceleration
jumps at the switches, so solvers restart there: :attr:`TravelProfile.breakpoints`.
At a switch :meth:`TravelProfile.evaluate` returns the right-hand limit unless
``side="left"``.

One API for all users of the profile: the constant-acceleration formula exists once, in
:func:`kinematics` (plain Python, ``@jitable``: compiled kernels call it too). A solver
restarted at the breakpoints integrates over :meth:`TravelProfile.pieces` -- rows
``(t_start, t_end, L, V, a)`` of the pieces covering [t0, t1], L and V at the piece's start
-- and evaluates a piece with ``kinematics(t, row[0], row[2], row[3], row[4])``;
:func:`piece_rows` and :func:`piece_kinematics` do the same for output times, one-sided
like the integration (a time on a breakpoint belongs to the piece ending there).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .jit import jitable
from .params import ProfileParams

__all__ = ["Segment", "TravelProfile", "kinematics", "piece_rows", "piece_kinematics"]


@jitable
def kinematics(t, t_start, length, speed, accel):
    """``(L, V, a)`` at ``t`` on a constant-acceleration piece starting at ``t_start`` with
    length ``length`` [m], speed ``speed`` [m/s] and acceleration ``accel`` [m/s2]; any
    arguments broadcasting under numpy, or scalars in compiled code."""
    tau = t - t_start
    return length + speed * tau + 0.5 * accel * tau * tau, speed + accel * tau, accel


def piece_rows(pieces: np.ndarray, times) -> np.ndarray:
    """Index of the piece (a row of :meth:`TravelProfile.pieces`) holding each time,
    one-sided like an integration restarted at the breakpoints: a time on a breakpoint
    belongs to the piece ending there."""
    return np.clip(np.searchsorted(pieces[:, 0], times, side="left") - 1, 0, len(pieces) - 1)


def piece_kinematics(pieces: np.ndarray, rows, times) -> tuple[np.ndarray, np.ndarray,
                                                                np.ndarray]:
    """``(L, V, a)`` at ``times`` from the pieces ``rows`` (:func:`piece_rows`)."""
    return kinematics(times, pieces[rows, 0], pieces[rows, 2], pieces[rows, 3],
                      pieces[rows, 4])


@dataclass(frozen=True)
class Segment:
    """One constant-acceleration piece: for ``t_start <= t < t_end``,
    ``L = length + speed*(t - t_start) + accel*(t - t_start)**2/2``."""

    t_start: float  # s
    t_end: float  # s (inf for the final rest)
    length: float  # m, L at t_start
    speed: float  # m/s, signed L' at t_start
    accel: float  # m/s2, signed L'' on the segment


class TravelProfile:
    """Trapezoidal or constant-speed travel from ``initial_length`` to ``final_length``.

    Parameters
    ----------
    params : ProfileParams
        Lengths, speed and accelerations (all magnitudes); the direction of travel is
        the sign of ``final_length - initial_length`` (down when the rope lengthens).
    """

    def __init__(self, params: ProfileParams):
        self.params = params
        p = params
        s = 1.0 if p.final_length > p.initial_length else -1.0
        travel = abs(p.final_length - p.initial_length)
        v = p.travel_speed
        segs: list[Segment] = []
        if p.profile_kind == "constant_speed":
            t_stop = travel / v
            segs.append(Segment(0.0, t_stop, p.initial_length, s * v, 0.0))
        else:
            t_acc = v / p.acceleration
            d_acc = 0.5 * v * t_acc
            t_dec = v / p.deceleration
            d_dec = 0.5 * v * t_dec
            t_cruise = (travel - d_acc - d_dec) / v
            segs.append(Segment(0.0, t_acc, p.initial_length, 0.0, s * p.acceleration))
            t = t_acc
            length = p.initial_length + s * d_acc
            if t_cruise > 0.0:
                segs.append(Segment(t, t + t_cruise, length, s * v, 0.0))
                length += s * v * t_cruise
                t += t_cruise
            t_stop = t + t_dec
            segs.append(Segment(t, t_stop, length, s * v, -s * p.deceleration))
        segs.append(Segment(t_stop, np.inf, p.final_length, 0.0, 0.0))
        self.segments: tuple[Segment, ...] = tuple(segs)
        self._starts = np.array([sg.t_start for sg in segs])
        self._l = np.array([sg.length for sg in segs])
        self._v = np.array([sg.speed for sg in segs])
        self._a = np.array([sg.accel for sg in segs])

    @property
    def breakpoints(self) -> tuple[float, ...]:
        """Times [s] where the acceleration switches (segment starts after t = 0)."""
        return tuple(float(t) for t in self._starts[1:])

    @property
    def stop_time(self) -> float:
        """Time [s] at which the car comes to rest at ``final_length``."""
        return float(self._starts[-1])

    def breakpoints_within(self, t0: float, t1: float) -> list[float]:
        """Breakpoints strictly inside (t0, t1)."""
        return [t for t in self.breakpoints if t0 < t < t1]

    def segment_index(self, t, side: str = "right") -> np.ndarray:
        """Index of the segment holding ``t`` (at a switch: the later one, or the earlier
        one with ``side="left"``); times before 0 belong to the first segment."""
        idx = np.searchsorted(self._starts, np.asarray(t, dtype=float), side=side) - 1
        return np.clip(idx, 0, len(self._starts) - 1)

    def evaluate(self, t, side: str = "right") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(L, V, a)`` at times ``t`` (any shape): length [m], speed [m/s], acceleration [m/s2]."""
        t = np.asarray(t, dtype=float)
        i = self.segment_index(t, side)
        return kinematics(t, self._starts[i], self._l[i], self._v[i], self._a[i])

    def evaluate_segment(self, index: int, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(L, V, a)`` from the polynomial of segment ``index`` (one-sided at its ends:
        what a solver restarted at the breakpoints must use)."""
        sg = self.segments[index]
        t = np.asarray(t, dtype=float)
        length, speed, _ = kinematics(t, sg.t_start, sg.length, sg.speed, sg.accel)
        return length, speed, np.full(np.shape(t), sg.accel)

    def pieces(self, t0: float, t1: float) -> np.ndarray:
        """Rows ``(t_start, t_end, L, V, a)`` of the constant-acceleration pieces covering
        [t0, t1] (split at the breakpoints; L [m] and V [m/s] at each piece's start)."""
        rows = []
        for sg in self.segments:
            a, b = max(t0, sg.t_start), min(t1, sg.t_end)
            if b > a:
                length, speed, accel = kinematics(a, sg.t_start, sg.length, sg.speed,
                                                  sg.accel)
                rows.append((a, b, length, speed, accel))
        return np.array(rows, dtype=float)

    def intervals(self, t0: float, t1: float) -> list[tuple[int, float, float]]:
        """``(segment index, start, end)`` pieces covering [t0, t1] split at the breakpoints."""
        cuts = [t0] + self.breakpoints_within(t0, t1) + [t1]
        return [(int(self.segment_index(0.5 * (a + b))), a, b) for a, b in zip(cuts[:-1], cuts[1:])]

    def length(self, t) -> np.ndarray:
        """Rope length L(t) [m]."""
        return self.evaluate(t)[0]

    def speed(self, t) -> np.ndarray:
        """Signed speed V(t) = L'(t) [m/s]."""
        return self.evaluate(t)[1]

    def acceleration(self, t, side: str = "right") -> np.ndarray:
        """Signed acceleration a(t) = L''(t) [m/s2] (right-continuous by default)."""
        return self.evaluate(t, side)[2]

    def time_at_length(self, length: float) -> float:
        """First time [s] at which L(t) reaches ``length`` [m]; ``ValueError`` if never."""
        lo, hi = sorted((self.params.initial_length, self.params.final_length))
        if not lo <= length <= hi:
            raise ValueError(f"length = {length!r} m is never reached; valid range: [{lo:g}, {hi:g}]")
        for sg in self.segments:
            l_end = self.evaluate(min(sg.t_end, self.stop_time), side="left")[0]
            if (sg.length - length) * (l_end - length) <= 0.0:
                d = length - sg.length
                if sg.accel == 0.0:
                    return float(sg.t_start + (d / sg.speed if sg.speed else 0.0))
                # sg.length + speed*tau + accel*tau^2/2 = length, smallest tau >= 0
                disc = max(sg.speed ** 2 + 2.0 * sg.accel * d, 0.0)
                roots = [(-sg.speed + sq) / sg.accel for sq in (np.sqrt(disc), -np.sqrt(disc))]
                tau = min(r for r in roots if r >= -1e-12)
                return float(sg.t_start + max(tau, 0.0))
        return self.stop_time  # pragma: no cover - unreachable for lengths in range
