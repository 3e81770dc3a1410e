"""Independent methods on the paper's case: EL and Monte Carlo agree where both are exact."""

import numpy as np

from building_sway.moments.linearization import equivalent_linearization
from building_sway.montecarlo.engine import DEFAULT_DT, run_montecarlo
from building_sway.params import Parameters


def test_el_and_mc_agree_on_the_filter_statistics_within_4_standard_errors():
    """Var[v0] and Var[X] are exact in both (linear filter, Eq. 5.2): the EL values must lie
    within 4 standard errors of the Monte Carlo estimates at every output time (seed fixed;
    with 1000 samples and ~80 output times a chance failure has probability below 1e-2)."""
    p = Parameters()
    mc = run_montecarlo(p, n_samples=1000, seed=7, t_end=20.0, dt_output=8 * DEFAULT_DT,
                        progress=False)
    el = equivalent_linearization(p, times=mc.times)
    assert mc.success and el.success
    for s in ("v0", "X", "v0_dot"):
        z_var = np.abs(el.variance(s)[1:] - mc.variance(s)[1:]) / mc.se_variance(s)[1:]
        z_mean = np.abs(el.mean(s)[1:] - mc.mean(s)[1:]) / mc.se_mean(s)[1:]
        assert z_var.max() < 4.0, (s, z_var.max())
        assert z_mean.max() < 4.0, (s, z_mean.max())
    # early in the run (before the resonance) the rope's mean agrees too
    early = mc.times <= 10.0
    z = np.abs(el.mean("q1")[early][1:] - mc.mean("q1")[early][1:]) / mc.se_mean("q1")[early][1:]
    assert z.max() < 4.0
