"""building-sway: lift ropes of time-varying length in tall, swaying buildings.

The non-linear cable-car model of Weber, Iwankiewicz & Kaczmarczyk (2019) for N rope
modes, its deterministic response to harmonic sway, equivalent linearization and Monte
Carlo of its response to narrow-band random sway, and FMI co-simulation components.
Importing the package does no work; import the submodules you need.
"""

__version__ = "0.1.0"

__all__ = [
    "__version__",
    # the layers of ARCHITECTURE.md, lowest first
    # 1 core
    "errors",
    "validation",
    "jit",
    "archives",
    "params",
    "profile",
    "results",
    # 2 equations
    "model",
    "sway",
    # 3 solvers
    "deterministic",
    "frequencies",
    "moments",
    "montecarlo",
    # 4 FMI
    "fmu",
    "cosim",
    # 5 scale-out and test support
    "ensemble",
    "testing",
    # 7 interface
    "cli",
]
