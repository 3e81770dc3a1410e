"""Which adapter of the slave interface runs a component (:func:`open_slave`)."""

from __future__ import annotations

from ..errors import FMUError
from .slave import Slave

__all__ = ["open_slave"]


def open_slave(component, options=None) -> Slave:
    """The adapter of ``component`` (by its FMI version and the interface the system chose
    for it), instantiated. ``options``: the master's configuration (integrator settings of
    model-exchange components)."""
    if component.interface == "ModelExchange":
        from .model_exchange import ModelExchangeSlave

        return ModelExchangeSlave(component, options)
    if component.fmi_version == 2:
        from .fmi2 import FMI2Slave

        return FMI2Slave(component)
    if component.fmi_version == 3:
        from .fmi3 import FMI3Slave

        return FMI3Slave(component)
    raise FMUError(f"component {component.name!r}: FMI {component.fmi_version} is not "
                   "supported")
