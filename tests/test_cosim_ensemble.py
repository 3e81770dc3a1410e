"""Ensembles through co-simulation: the statistics object of the in-process Monte Carlo
engine, bit-identical for any number of worker processes, agreeing with the engine within
4 standard errors."""

from __future__ import annotations

import numpy as np
import pytest

from building_sway.cosim.ensemble import EnsembleConfig, run_cosim_ensemble
from building_sway.cosim.master import MasterConfig, run_cosim
from building_sway.cosim.standard import write_standard_system
from building_sway.cosim.system import load_system
from building_sway.errors import ParameterError
from building_sway.montecarlo.engine import run_montecarlo
from building_sway.params import Parameters
from building_sway.montecarlo.stats import EnsembleStatistics
from test_cosim_helpers import lag_component, real_fmus, small_fmus, write_system  # noqa: F401

pytestmark = pytest.mark.fmu


@pytest.fixture(scope="module")
def narrowband_ssp(real_fmus, tmp_path_factory):
    return write_standard_system(tmp_path_factory.mktemp("ens") / "nb.ssp", fmus=real_fmus,
                                 mode="narrowband")


@pytest.mark.slow
def test_ensemble_matches_in_process_montecarlo(narrowband_ssp):
    """200 co-simulation runs (step 0.02 s, 2 worker processes) against 4000 Monte Carlo
    samples of the engine (dt = 1/56 s): mean and variance of q1 and uM at t = 0.5 .. 4 s
    agree within 4 standard errors of their difference, sqrt(se_cosim^2 + se_mc^2)."""
    t_end, out, h = 4.0, 0.5, 0.02
    cfg = EnsembleConfig(master=MasterConfig(step=h, t_end=t_end, record_every=round(out / h)),
                         n_samples=200, seed=1000, n_workers=2, block_size=10)
    cos = run_cosim_ensemble(narrowband_ssp, cfg)
    assert isinstance(cos, EnsembleStatistics)
    assert cos.success, cos.message
    assert cos.labels == ("q1", "q1_dot", "uM", "uM_dot", "v0", "v0_dot", "X")
    assert cos.n_samples == 200 and cos.dt == h
    np.testing.assert_allclose(cos.times, np.arange(9) * out, rtol=0, atol=1e-12)
    mc = run_montecarlo(Parameters(), n_samples=4000, seed=7, dt=1 / 56, t_end=t_end,
                        dt_output=out, progress=False)
    np.testing.assert_allclose(mc.times, cos.times, rtol=0, atol=1e-12)
    # both start from the same deterministic state
    np.testing.assert_allclose(cos.means[0], mc.means[0], rtol=0, atol=1e-15)
    for label in ("q1", "uM"):
        for stat, se in (("mean", "se_mean"), ("variance", "se_variance")):
            a, b = getattr(cos, stat)(label)[1:], getattr(mc, stat)(label)[1:]
            tol = 4.0 * np.hypot(getattr(cos, se)(label)[1:], getattr(mc, se)(label)[1:])
            assert np.all(np.abs(a - b) <= tol), (label, stat, (a - b) / tol * 4)
        assert np.all(cos.variance(label)[1:] > 0)


@pytest.mark.slow
def test_ensemble_is_bit_identical_for_any_worker_count(narrowband_ssp):
    master = MasterConfig(step=0.05, t_end=0.5)
    one = run_cosim_ensemble(narrowband_ssp, EnsembleConfig(master=master, n_samples=5, seed=3,
                                                            block_size=2, n_workers=1))
    two = run_cosim_ensemble(narrowband_ssp, EnsembleConfig(master=master, n_samples=5, seed=3,
                                                            block_size=2, n_workers=2))
    np.testing.assert_array_equal(one.means, two.means)
    np.testing.assert_array_equal(one.variances, two.variances)
    # and equal to the statistics of five separate runs with seeds 3..7
    with load_system(narrowband_ssp) as system:
        runs = [run_cosim(system, MasterConfig(step=0.05, t_end=0.5, record=("car.q1",)),
                          parameters={"building.seed": s}).value("car.q1") for s in range(3, 8)]
    runs = np.array(runs)
    i = one.index("q1")
    np.testing.assert_allclose(one.means[:, i], runs.mean(axis=0), rtol=1e-12, atol=1e-20)
    np.testing.assert_allclose(one.variances[1:, i], runs.var(axis=0, ddof=1)[1:], rtol=1e-9,
                               atol=0)


def test_failed_runs_are_counted_and_reported(small_fmus, tmp_path):
    """Seeds 3 and 4 set the probe's fail_status: fmi2Error and fmi2Fatal at t = 0.3 s."""
    src = "resources/Probe.fmu"
    comps = [lag_component("lag1", src, x0=1.0), lag_component("lag2", src, fail_time=0.35)]
    path = write_system(tmp_path / "p.ssp", comps,
                        [("lag2", "y", "lag1", "u"), ("lag1", "y", "lag2", "u")],
                        {src: small_fmus["probe"]})
    cfg = EnsembleConfig(master=MasterConfig(step=0.1, t_end=1.0), n_samples=2, seed=3,
                         seed_parameter="lag2.fail_status", n_workers=1)
    stats = run_cosim_ensemble(path, cfg)
    assert not stats.success and stats.n_diverged == 2
    assert stats.labels == ("lag1.y", "lag1.n_steps", "lag2.y", "lag2.n_steps")
    assert "2 of 2 runs failed; the first (sample 0, seed 3) at t = 0.3 s" in stats.message
    assert "fmi2Error" in stats.message
    assert np.all(np.isfinite(stats.means[:4])) and np.all(np.isnan(stats.means[4:]))


@pytest.mark.parametrize("kwargs, match", [
    (dict(n_samples=0), "n_samples = 0 is invalid"),
    (dict(n_samples=1), r"n_samples = 1 is invalid; valid range: an integer in \[2, inf\)"),
    (dict(n_samples=2, seed=2 ** 31 - 1), "seed = 2147483647 is invalid"),
    (dict(n_samples=2, master=MasterConfig(step=0.1, t_end=1.0, error_control=1e-3)),
     "error_control must be None for an ensemble"),
])
def test_ensemble_config_validation(kwargs, match):
    kwargs.setdefault("master", MasterConfig(step=0.1, t_end=1.0))
    with pytest.raises(ParameterError, match=match):
        EnsembleConfig(**kwargs)


def test_bad_seed_parameter(narrowband_ssp):
    cfg = EnsembleConfig(master=MasterConfig(step=0.1, t_end=1.0), n_samples=2,
                         seed_parameter="car.car_mass")
    with pytest.raises(ParameterError, match="seed_parameter = 'car.car_mass' is invalid"):
        run_cosim_ensemble(narrowband_ssp, cfg)
