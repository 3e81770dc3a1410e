"""Build a system in code, run it, read the results.

Dahlquist (x' = -k x, an FMI 3.0 co-simulation FMU) drives a Feedthrough FMU (FMI 2.0)
through a connection with a linear transformation y = 2 x + 1; run with Gauss-Seidel for
2 s at a communication step of 0.1 s:

    python examples/01_build_a_system_in_code.py [DAHLQUIST.fmu FEEDTHROUGH.fmu]
"""

import sys
import tempfile
from pathlib import Path

from building_sway.cosim import MasterConfig, SystemBuilder, load_system, run_cosim

from _fmus import reference_fmu

source = Path(sys.argv[1]) if len(sys.argv) > 2 else reference_fmu(3, "Dahlquist")
sink = Path(sys.argv[2]) if len(sys.argv) > 2 else reference_fmu(2, "Feedthrough")

b = SystemBuilder("demo")
b.add("source", source, parameters={"k": 2.0})        # parameters in the FMU's own types
b.add("sink", sink, parameters={"Boolean_input": True})
b.connect("source.x", "sink.Float64_continuous_input", factor=2.0, offset=1.0)

with tempfile.TemporaryDirectory() as tmp:
    path = b.write(Path(tmp) / "demo.ssp", stop_time=2.0, step=0.1)
    with load_system(path) as system:
        for warning in system.warnings:      # e.g. inputs left at their start values
            print("warning:", warning)
        result = run_cosim(system, MasterConfig(step=0.1, t_end=2.0,
                                                algorithm="gauss-seidel"))

print(result.message)
x, y = result.value("source.x"), result.value("sink.Float64_continuous_output")
for t, xi, yi in list(zip(result.times, x, y))[:4]:
    print(f"t = {t:.1f} s: x = {xi:.6f}, 2 x + 1 = {yi:.6f}")
assert abs(y[-1] - (2 * x[-1] + 1)) < 1e-12
print("sink.Boolean_output:", result.value("sink.Boolean_output")[-1])
