"""Building the project's FMUs (FMI 2.0 co-simulation, pythonfmu 0.7.0, Linux x86-64).

:data:`CATALOGUE` lists the FMUs, one :class:`FMUEntry` each (:mod:`.catalogue`):
``CableCar`` (the cable-car model, slave ``fmu_src/cable_car_slave.py``) and
``BuildingSway`` (the top-of-rope sway, ``fmu_src/building_sway_slave.py``);
:func:`build_fmus` builds every one of them (:data:`FMU_NAMES`).

Modules: :mod:`.catalogue` (the FMUs), :mod:`.build` (the build), :mod:`.bundle` (packaging
the slaves with the model core under a build-unique name, and the entry scripts generated
from the catalogue), :mod:`.native` (the native shim that lets non-Python hosts run the
FMUs; C sources in ``shim/``).
"""

from .build import build_fmus
from .catalogue import CATALOGUE, FMU_NAMES, FMUEntry

__all__ = ["build_fmus", "CATALOGUE", "FMU_NAMES", "FMUEntry"]
