"""Test support shipped with the package (the library itself never imports it): small FMUs
for tests and benchmarks (:mod:`.probe_fmus`: a pythonfmu linear lag and a C probe) and the
linear test pair of the co-simulation master with its closed-form answers
(:mod:`.linear_pair`)."""

from .linear_pair import LinearPair, write_pair_system
from .probe_fmus import build_linear_lag_fmu, build_probe_fmu

__all__ = ["LinearPair", "write_pair_system", "build_linear_lag_fmu", "build_probe_fmu"]
