"""Statistics of a system over many seeds of its noise FMU: the standard building-sway
system (BuildingSway -> CableCar) under narrow-band sway.

    python examples/04_ensemble_over_seeds.py [N_SAMPLES]

Builds the project's FMUs (a few seconds), writes the system, runs N_SAMPLES (default 16)
co-simulations of 5 s in parallel processes and prints mean and standard deviation of the
rope's first modal coordinate with their standard errors.
"""

import sys
import tempfile
from pathlib import Path

import numpy as np

from building_sway.cosim import MasterConfig, write_standard_system
from building_sway.cosim.ensemble import EnsembleConfig, run_cosim_ensemble

def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 16
    with tempfile.TemporaryDirectory() as tmp:
        ssp = write_standard_system(Path(tmp) / "narrowband.ssp", mode="narrowband", t_end=5.0)
        stats = run_cosim_ensemble(ssp, EnsembleConfig(
            master=MasterConfig(step=0.05, t_end=5.0), n_samples=n, seed=1, block_size=4,
            progress=False))

    print(stats.message)
    for t in (1.0, 3.0, 5.0):
        i = int(np.argmin(np.abs(stats.times - t)))
        print(f"t = {stats.times[i]:.2f} s: E[q1] = {stats.mean('q1')[i]: .3e} "
              f"+- {stats.se_mean('q1')[i]:.1e} m, sd = {stats.std('q1')[i]:.3e} m")


if __name__ == "__main__":  # the runs go to worker processes, which import this file
    main()
