"""Run your own FMU through co-simulation and through model exchange, and compare.

    python examples/03_your_own_fmu.py [MODEL.fmu [T_END [STEP]]]

(default: the Reference FMU VanDerPol, FMI 3.0). Model exchange is stepped by the master's
integrator (fmpy's CVODE here; "euler", or a scipy method such as "DOP853", are options).
"""

import sys
import tempfile
from pathlib import Path

import numpy as np

from building_sway.cosim import MasterConfig, SystemBuilder, load_system, run_cosim

from _fmus import reference_fmu

fmu = Path(sys.argv[1]) if len(sys.argv) > 1 else reference_fmu(3, "VanDerPol")
t_end = float(sys.argv[2]) if len(sys.argv) > 2 else 5.0
step = float(sys.argv[3]) if len(sys.argv) > 3 else 0.01

b = SystemBuilder("mine")
b.add("m", fmu)
with tempfile.TemporaryDirectory() as tmp:
    path = b.write(Path(tmp) / "mine.ssp")
    results = {}
    for interface in ("CoSimulation", "ModelExchange"):
        try:
            with load_system(path, interface=interface) as system:
                results[interface] = run_cosim(system, MasterConfig(
                    step=step, t_end=t_end, integrator="cvode", integrator_rtol=1e-8))
        except ValueError as exc:                           # e.g. no such interface
            print(f"{interface}: {exc}")

for interface, res in results.items():
    print(f"{interface}: {res.message}")
if len(results) == 2:
    cs, me = results["CoSimulation"], results["ModelExchange"]
    for label in cs.labels:
        a, b_ = np.asarray(cs.value(label)), np.asarray(me.value(label))
        if a.dtype.kind == "f" and len(a) == len(b_):
            print(f"{label}: largest |CS - ME| = {np.max(np.abs(a - b_)):.3g} (the FMU's own "
                  "fixed-step solver in CS against an adaptive integrator in ME)")
