"""Load an SSP a tool wrote, choose what to record, write CSV and use the structured array.

Without arguments this writes a small SSP first (Stair -> Feedthrough); give your own:

    python examples/02_load_an_ssp_and_record.py [SYSTEM.ssp STEP T_END OUTPUT ...]

Stair asks the importer to end the simulation at 9 s: the run ends there, successfully.
"""

import sys
import tempfile
from pathlib import Path

from building_sway.cosim import MasterConfig, SystemBuilder, load_system, run_cosim

from _fmus import reference_fmu

tmp = Path(tempfile.mkdtemp())
if len(sys.argv) > 3:
    path, step, t_end = Path(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3])
    record = tuple(sys.argv[4:]) or None                # default: every output
else:
    b = SystemBuilder("stairs")
    b.add("stair", reference_fmu(3, "Stair"))
    b.add("ft", reference_fmu(3, "Feedthrough"))
    b.connect("stair.counter", "ft.Int32_input")
    path = b.write(tmp / "stairs.ssp", stop_time=10.0, step=0.2)
    step, t_end, record = 0.2, 10.0, ("stair.counter", "ft.Int32_output", "ft.String_output")

with load_system(path) as system:                         # checks the SSP against the FMUs
    print("components:", ", ".join(system.components), "| order:", " -> ".join(system.order))
    result = run_cosim(system, MasterConfig(step=step, t_end=t_end, record=record))

print(result.message)                                     # names the component that ended it
print("columns and dtypes:", result.data.dtype)           # a numpy structured array
csv = result.to_csv(tmp / "result.csv")                   # written atomically
print(f"wrote {csv}: {len(result.times)} rows up to t = {result.t_reached:g} s")
