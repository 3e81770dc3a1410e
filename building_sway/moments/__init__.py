"""Moment methods: equations for the mean, covariance and higher moments of the cable-car
SDE (3.4)-(3.6) under narrow-band sway.

Two families on one engine skeleton (a compiled Dormand-Prince 5(4) driven piece by piece
over the travel profile, :mod:`.ode`):

* Gaussian equivalent linearization, the paper's method (Eqs. 4.3, 4.17-4.19):
  :func:`equivalent_linearization` (:mod:`.linearization`, kernels in :mod:`.el_kernels`,
  Gaussian expectations in :mod:`.gaussian`);
* non-Gaussian cumulant-neglect closures of order K: :func:`moment_closure`
  (:mod:`.closure`; the generic engine for any polynomial SDE in :mod:`.engine`, the closed
  moment equations in :mod:`.moment_system` from the drift's polynomial structure
  :mod:`.polydrift` and the cumulant relations :mod:`.cumulants`; the quasi-static car
  frame in :mod:`.car_frame` and the map back to the model's coordinates in
  :mod:`.moment_maps`; checks in :mod:`.closure_result`).

:func:`linearize_moments` is the one entry point by method name (``"gaussian"``,
``"cumulant2"``, ``"cumulant3"``, ``"cumulant4"``). A new closure adds its method to
:data:`.closure.METHODS` (or a module of its own called from :func:`linearize_moments`)
and returns a :class:`MomentResult`.
"""

from .closure import LINEARIZE_METHODS, METHODS, linearize_moments, moment_closure
from .closure_result import ClosureResult
from .engine import closure_tables, integrate_closure, stationary_closure
from .linearization import (MomentResult, equivalent_linearization, initial_moments,
                            integrate_moments, linear_coefficient_hook)

__all__ = ["MomentResult", "ClosureResult", "equivalent_linearization", "moment_closure",
           "linearize_moments", "METHODS", "LINEARIZE_METHODS", "integrate_moments",
           "initial_moments", "linear_coefficient_hook", "closure_tables",
           "integrate_closure", "stationary_closure"]
