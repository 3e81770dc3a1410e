"""Why error control cannot converge: components whose outputs stand still between the
points of their own internal step grid.

Error control (local step doubling, :mod:`building_sway.cosim.stepping`, and global
Richardson control, :mod:`building_sway.cosim.extrapolation`) estimates the *coupling*
error: how the results change when the communication step is halved. A co-simulation FMU
integrating with its own fixed internal step changes its outputs only when a
communication point passes a point of that grid; below the grid, halving the step no
longer changes them, the estimate stops falling, and no step is small enough.
:class:`GridWatch` counts the steps in which each component's outputs moved and names the
component (and the ones downstream that only follow it), so that the master stops at once
with that diagnosis instead of halving the step to its limit.

What error control cannot see: an FMU's own error (its internal integration) does not
change with the communication step, and a system without connections has no coupling
error at all; there the estimate is zero whatever the FMUs' accuracy.
"""

from __future__ import annotations

import numpy as np

__all__ = ["GridWatch", "grid_message"]


class GridWatch:
    """Which components' outputs stand still over steps of the h chain.

    A co-simulation FMU that integrates with its own fixed internal step (the Reference
    FMUs do) changes its outputs only when a communication point passes a point of its
    grid; at communication steps below that grid most steps leave its outputs unchanged,
    and the coupling error stops falling with h: step doubling cannot converge there.
    """

    def __init__(self, coupler):
        # each component's outputs are one contiguous slice of Y, in order
        slices = sorted(coupler.y_slices.items(), key=lambda item: item[1])
        self._names = [comp for comp, _ in slices]
        self._starts = np.array([lo for _, (lo, _) in slices], dtype=np.intp)
        self._stop = slices[-1][1][1] if slices else 0
        self._last = np.full(self._stop, np.nan)  # NaN: the first step counts as moved
        self._moved = np.zeros(len(slices), dtype=np.int64)
        self.steps = 0
        self.components = coupler.system.components
        self.sources = {c: set() for c in self.components}
        for link in coupler.system.couplings:
            self.sources[link.dest].add(link.source)

    def stepped(self, y: np.ndarray) -> None:
        """Count the components whose outputs differ from those of the step before."""
        self.steps += 1
        if self._names:
            now = y[:self._stop]
            self._moved += np.logical_or.reduceat(now != self._last, self._starts)
            self._last[:] = now

    def report(self, h: float) -> list[tuple[str, float, float | None, tuple[str, ...]]]:
        """(component, fraction of steps its outputs moved, declared internal step or
        None, the components downstream that only follow it) of the components that stood
        still in a quarter of the steps or more, but moved in some."""
        still = {}
        for comp, moved in zip(self._names, self._moved.tolist()):
            frac = moved / self.steps if self.steps >= 8 else 1.0
            if 0.0 < frac <= 0.75 and moved > 1:
                still[comp] = frac
        # a component fed only by components that stand still follows them (direct
        # feedthrough): the cause is upstream
        causes = [c for c in still if not (self.sources[c] and self.sources[c] <= set(still))]
        followers = [c for c in still if c not in causes]
        return [(c, still[c], _declared_step(self.components[c]), tuple(followers))
                for c in (causes or list(still))]


def _declared_step(component) -> float | None:
    """The FMI 3.0 ``fixedInternalStepSize`` of a co-simulation FMU [s], if declared."""
    cs = getattr(component.model_description, "coSimulation", None)
    try:
        return float(getattr(cs, "fixedInternalStepSize", None))
    except (TypeError, ValueError):
        return None


def grid_message(frozen, h: float, cfg, worst: float, what: str = "global error control"
                 ) -> str:
    parts = []
    for comp, frac, declared, followers in frozen:
        grid = h / frac
        said = (f"; its model description declares fixedInternalStepSize = {declared:g} s"
                if declared else "")
        after = (f" (downstream, {', '.join(map(repr, followers))} follow it)"
                 if followers else "")
        parts.append(f"component {comp!r}: its outputs moved in only {100 * frac:.0f} % of "
                     f"the steps of h = {h:.6g} s, as an FMU that advances on its own "
                     f"internal step of about {grid:.3g} s does{said}{after}")
    return (f"{what} cannot converge: " + "; ".join(parts) + ". Below that "
            "step the coupling error no longer falls with h (estimated error "
            f"{worst:.3g} times the tolerance). Run such a system with fixed steps that are "
            "multiples of the internal step, or with a looser tolerance")
