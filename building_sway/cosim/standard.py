"""The standard building-sway system: BuildingSway feeding CableCar, as an SSP archive.

Components and connections::

    building (BuildingSway FMU) --v0, v0_dot, v0_ddot, v0_dddot--> car (CableCar FMU)

The four connections carry the displacement, velocity, acceleration and jerk of the sway
at the top of the rope; CableCar holds them over a communication step as a cubic Taylor
polynomial (see ``fmu_src/cable_car_slave.py``). The parameter values are those of a
:class:`~building_sway.params.Parameters` (every FMU parameter that is a field of it) plus
the BuildingSway ``mode`` and ``seed``. Run it with the Jacobi algorithm: it hands the car
the sway at the start of each step, which is what the car's input polynomial expects;
Gauss-Seidel would hand it the sway at the end of the step.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Mapping

from ..params import Parameters, check_sway_source
from .builder import connectors_of, parameter_values
from .ssp import ComponentSpec, ConnectionSpec, SystemDescription, write_ssp
from .variables import read_variables

__all__ = ["SWAY_SIGNALS", "standard_labels", "standard_description",
           "write_standard_system"]

#: The connected outputs of BuildingSway (= inputs of CableCar).
SWAY_SIGNALS = ("v0", "v0_dot", "v0_ddot", "v0_dddot")


def standard_labels(n_modes: int = 1) -> dict[str, str]:
    """State label of the Monte Carlo engine (``model.state_labels``) -> recorded output of
    the standard system, e.g. ``{"q1": "car.q1", ..., "X": "building.X"}``."""
    out = {f"q{r}": f"car.q{r}" for r in range(1, n_modes + 1)}
    out.update({f"q{r}_dot": f"car.q{r}_dot" for r in range(1, n_modes + 1)})
    out.update({"uM": "car.uM", "uM_dot": "car.uM_dot", "v0": "building.v0",
                "v0_dot": "building.v0_dot", "X": "building.X"})
    return out


def _component(name: str, source: str, md, values: Mapping[str, object]) -> ComponentSpec:
    """The component running the FMU of model description ``md``, with its connectors and
    the entries of ``values`` that are parameters of the FMU (in the FMU's order)."""
    variables = read_variables(md)
    bound = {n: values[n] for n, v in variables.items()
             if v.causality == "parameter" and n in values}
    return ComponentSpec(name=name, source=source, connectors=connectors_of(variables),
                         parameters=parameter_values(variables, bound, name))


def standard_description(params: Parameters, *, building_md, car_md, mode: str = "harmonic",
                         seed: int = 0, step: float | None = 0.01, t_end: float | None = 60.0,
                         sources: Mapping[str, str] | None = None) -> SystemDescription:
    """The :class:`~building_sway.cosim.ssp.SystemDescription` of the standard system.

    Parameters
    ----------
    params : Parameters
    building_md, car_md : fmpy ModelDescription
        Of the BuildingSway and CableCar FMUs (give the connectors and parameter types).
    mode : str
        ``"harmonic"`` or ``"narrowband"``.
    seed : int
        BuildingSway seed (narrow-band noise), in [0, 2**31 - 1].
    step, t_end : float or None
        Default experiment: communication step [s] and stop time [s].
    sources : mapping, optional
        Component -> FMU source in the archive (default ``resources/BuildingSway.fmu``,
        ``resources/CableCar.fmu``).
    """
    check_sway_source(mode, seed)
    sources = dict(sources or {"building": "resources/BuildingSway.fmu",
                               "car": "resources/CableCar.fmu"})
    values = dict(params.flat())
    building = _component("building", sources["building"], building_md,
                          {**values, "mode": mode, "seed": seed})
    car = _component("car", sources["car"], car_md, values)
    return SystemDescription(
        name="building_sway", system="building_sway", components=(building, car),
        connections=tuple(ConnectionSpec("building", s, "car", s) for s in SWAY_SIGNALS),
        stop_time=t_end, step=step,
        description=f"lift rope and car in a swaying building ({mode} sway, seed {seed})")


def write_standard_system(out_path: str | os.PathLike, *, params: Parameters | None = None,
                          mode: str = "harmonic", seed: int = 0, step: float | None = 0.01,
                          t_end: float | None = 60.0,
                          fmus: Mapping[str, str | os.PathLike] | None = None) -> Path:
    """Write the standard system as an ``.ssp`` archive with both FMUs inside.

    Parameters
    ----------
    out_path : path
        The ``.ssp`` file (written atomically).
    params : Parameters, optional
        Model parameters (default: the paper's case); ``params.rope.n_modes`` fixes the
        CableCar build.
    mode, seed, step, t_end
        See :func:`standard_description`.
    fmus : mapping, optional
        ``{"BuildingSway": path, "CableCar": path}`` of already built FMUs; default: build
        them with :func:`building_sway.fmu.build_fmus` into a temporary folder.

    Returns
    -------
    Path
    """
    from fmpy import read_model_description

    params = Parameters() if params is None else params
    with tempfile.TemporaryDirectory(prefix="building_sway_standard_") as tmp:
        if fmus is None:
            from ..fmu import build_fmus

            fmus = build_fmus(tmp, n_modes=params.rope.n_modes)
        paths = {name: Path(fmus[name]) for name in ("BuildingSway", "CableCar")}
        desc = standard_description(
            params, building_md=read_model_description(str(paths["BuildingSway"])),
            car_md=read_model_description(str(paths["CableCar"])), mode=mode, seed=seed,
            step=step, t_end=t_end)
        files = {desc.component("building").source: paths["BuildingSway"],
                 desc.component("car").source: paths["CableCar"]}
        return write_ssp(desc, out_path, files=files)
