"""Co-simulation of any FMI 2.0 and 3.0 FMU described in SSP 1.0: SSP read/write (or a
system built in code), the master on fmpy (co-simulation FMUs, and model-exchange FMUs
stepped by an integrator inside the master; Jacobi and Gauss-Seidel, fixed steps or error
control with rollback, FMI status handling and termination), recording of every variable
type, ensembles over seeds, and the standard building-sway system.

Modules (one concept each; the package exports the names below, ensembles are
:mod:`.ensemble`):

``ssp``            SSP 1.0 ``SystemStructure.ssd`` and ``.ssp`` archives: the API (data model
                   ``ssp_model``, reading ``ssp_parse``, nested systems ``ssp_flatten``,
                   writing ``ssp_write``)
``units``          SSP/FMI units (``ssc:BaseUnit``) and conversions between them
``system``         a system checked against its FMUs (:func:`load_system`)
``graph``          connection graph: Gauss-Seidel order, cycles
``builder``        :class:`SystemBuilder`: a system built in code, written as an SSP
``variables``      FMU variables of every type: value types, parsing, checking
``transforms``     what a connection does to a value: SSP transformations, units
``graph``          (also) direct-feedthrough loops
``slave``          the slave interface every FMU runs through, status handling
``adapters``       which adapter runs a component: ``fmi2`` (FMI 2.0 co-simulation),
                   ``fmi3`` (FMI 3.0 co-simulation), ``model_exchange`` (either version,
                   stepped by ``integrators``)
``coupling``       data exchange, one Jacobi / Gauss-Seidel communication step
``master``         :class:`MasterConfig`, :class:`Master`, :class:`CosimResult`: life cycle,
                   status handling
``stepping``       step control: fixed steps with discard retries, step doubling
``extrapolation``  global error control (Richardson extrapolation of h, 2h, 4h chains)
``diagnostics``    why error control cannot converge (FMUs on their own step grid)
``recorder``       recorded outputs -> structured array / CSV
``ensemble``       :func:`run_cosim_ensemble` -> ``stats.EnsembleStatistics``
``standard``       the standard system BuildingSway -> CableCar
"""

from .builder import SystemBuilder
from .master import ALGORITHMS, INTEGRATORS, CosimResult, Master, MasterConfig, run_cosim
from .recorder import Recorder
from .ssp import (ComponentSpec, ConnectionSpec, ConnectorSpec, ParameterValue,
                  SystemDescription, parse_ssd, read_ssd, write_ssp)
from .standard import standard_description, standard_labels, write_standard_system
from .system import System, load_system

__all__ = [
    "load_system", "System", "SystemBuilder", "MasterConfig", "CosimResult", "Master",
    "run_cosim", "INTEGRATORS",
    "ALGORITHMS", "Recorder", "read_ssd", "parse_ssd", "write_ssp", "SystemDescription",
    "ComponentSpec", "ConnectionSpec", "ConnectorSpec", "ParameterValue",
    "write_standard_system", "standard_description", "standard_labels",
]
