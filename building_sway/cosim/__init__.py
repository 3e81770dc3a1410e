"""Co-simulation of FMI 2.0 FMUs described in SSP 1.0: SSP read/write, the master on fmpy
(Jacobi and Gauss-Seidel, fixed steps or step doubling with rollback, FMI status handling),
recording, ensembles over seeds, and the standard building-sway system.

Modules (one concept each; the package exports the names below, ensembles are
:mod:`.ensemble`):

``ssp``            SSP 1.0 ``SystemStructure.ssd`` and ``.ssp`` archives: the API (data model
                   ``ssp_model``, reading ``ssp_parse``, nested systems ``ssp_flatten``,
                   writing ``ssp_write``)
``units``          SSP/FMI units (``ssc:BaseUnit``) and conversions between them
``system``         a system checked against its FMUs (:func:`load_system`)
``graph``          connection graph: Gauss-Seidel order, cycles
``slave``          one FMU instance through fmpy's ``FMU2Slave``, status handling
``coupling``       data exchange, one Jacobi / Gauss-Seidel communication step
``master``         :class:`MasterConfig`, :class:`Master`, :class:`CosimResult`: life cycle,
                   status handling
``stepping``       step control: fixed steps with discard retries, step doubling
``recorder``       recorded outputs -> structured array / CSV
``ensemble``       :func:`run_cosim_ensemble` -> ``stats.EnsembleStatistics``
``standard``       the standard system BuildingSway -> CableCar
"""

from .master import ALGORITHMS, CosimResult, Master, MasterConfig, run_cosim
from .recorder import Recorder
from .ssp import (ComponentSpec, ConnectionSpec, ConnectorSpec, ParameterValue,
                  SystemDescription, parse_ssd, read_ssd, write_ssp)
from .standard import standard_description, standard_labels, write_standard_system
from .system import System, load_system

__all__ = [
    "load_system", "System", "MasterConfig", "CosimResult", "Master", "run_cosim",
    "ALGORITHMS", "Recorder", "read_ssd", "parse_ssd", "write_ssp", "SystemDescription",
    "ComponentSpec", "ConnectionSpec", "ConnectorSpec", "ParameterValue",
    "write_standard_system", "standard_description", "standard_labels",
]
