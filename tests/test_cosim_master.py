"""The master on the linear test pair (exact references) and on failing FMUs.

Two first-order lags in a loop, each FMU integrating exactly with its input held, so that
the co-simulation is the discrete recursion z_{n+1} = M z_n with M_J (Jacobi) or M_GS
(Gauss-Seidel) of building_sway.testing.linear_pair, Eq. (3): the master must reproduce it
to round-off, detect the divergence of Jacobi where rho(M_J) > 1 while Gauss-Seidel stays
stable, and handle every FMI status.
"""

from __future__ import annotations

import logging

import numpy as np
import pytest
import scipy.linalg

from building_sway.testing.linear_pair import LinearPair, observed_growth, write_pair_system
from building_sway.cosim.master import Master, MasterConfig, run_cosim
from building_sway.cosim.system import load_system
from building_sway.errors import ParameterError
from building_sway.results import read_csv
from test_cosim_helpers import probe_pair, small_fmus  # noqa: F401

pytestmark = pytest.mark.fmu

WEAK = LinearPair(a1=1.0, k1=0.5, a2=2.0, k2=-1.5)
STRONG = LinearPair(a1=1.0, k1=10.0, a2=1.0, k2=-10.0)  # continuous system stable for all k
Z0 = (1.0, -0.5)
REC = ("lag1.y", "lag2.y")


@pytest.fixture(scope="module", params=["lag", "probe"])
def weak_system(request, small_fmus, tmp_path_factory):
    """The weak pair with the pythonfmu LinearLag and with the C Probe FMU."""
    path = write_pair_system(tmp_path_factory.mktemp("pair") / "weak.ssp",
                             small_fmus[request.param], WEAK, x0=Z0)
    with load_system(path) as system:
        yield system


@pytest.fixture(scope="module")
def strong_system(small_fmus, tmp_path_factory):
    path = write_pair_system(tmp_path_factory.mktemp("pair") / "strong.ssp",
                             small_fmus["lag"], STRONG, x0=(1.0, 0.0))
    with load_system(path) as system:
        yield system


# --- exact recursion ------------------------------------------------------------------------

@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_pair_equals_closed_form_recursion(weak_system, algorithm):
    h, n = 0.1, 80
    res = run_cosim(weak_system, MasterConfig(step=h, t_end=n * h, algorithm=algorithm,
                                              record=REC))
    assert res.success, res.message
    np.testing.assert_array_equal(res.times, np.arange(n + 1) * h)  # integer tick grid
    ref = WEAK.recursion(Z0, h, n, algorithm)
    np.testing.assert_allclose(res.values(), ref, rtol=1e-14, atol=1e-16)
    # ... which is the matrix power M^n z0 of Eq. (3)
    m = WEAK.matrix(h, algorithm)
    powers = np.array([np.linalg.matrix_power(m, k) @ Z0 for k in range(n + 1)])
    np.testing.assert_allclose(res.values(), powers, rtol=1e-12, atol=1e-15)
    assert res.n_steps == n and res.n_fmu_steps == 2 * n


def test_jacobi_and_gauss_seidel_differ_as_theory_says(weak_system):
    """Step 1 from z0: Jacobi gives M_J z0, Gauss-Seidel feeds lag 2 the new x1."""
    h = 0.1
    jac = run_cosim(weak_system, MasterConfig(step=h, t_end=h, record=REC))
    gs = run_cosim(weak_system, MasterConfig(step=h, t_end=h, record=REC,
                                             algorithm="gauss-seidel"))
    x1 = WEAK.matrix(h)[0] @ Z0
    np.testing.assert_allclose(jac.values()[1, 0], x1, rtol=1e-15, atol=0)
    np.testing.assert_allclose(gs.values()[1, 0], x1, rtol=1e-15, atol=0)  # lag 1 the same
    phi2, gamma2 = WEAK.matrix(h)[1, 1], WEAK.matrix(h)[1, 0]
    np.testing.assert_allclose(jac.values()[1, 1], phi2 * Z0[1] + gamma2 * Z0[0], rtol=1e-14,
                               atol=0)
    np.testing.assert_allclose(gs.values()[1, 1], phi2 * Z0[1] + gamma2 * x1, rtol=1e-14, atol=0)
    assert gs.order == ("lag1", "lag2") and gs.cycles == (("lag1", "lag2"),)
    assert any("cycle lag1 -> lag2: broken at 'lag1'" in w for w in gs.warnings)


def test_gauss_seidel_order_override(weak_system):
    h, n = 0.1, 20
    res = run_cosim(weak_system, MasterConfig(step=h, t_end=n * h, algorithm="gauss-seidel",
                                              order=("lag2", "lag1"), record=REC))
    # lag 2 first: swap the roles of the two lags in the recursion
    swapped = LinearPair(a1=WEAK.a2, k1=WEAK.k2, a2=WEAK.a1, k2=WEAK.k1)
    ref = swapped.recursion(Z0[::-1], h, n, "gauss-seidel")[:, ::-1]
    np.testing.assert_allclose(res.values(), ref, rtol=1e-14, atol=1e-16)


# --- divergence ----------------------------------------------------------------------------------

def test_strong_coupling_jacobi_diverges_and_is_reported(strong_system):
    h, limit = 0.1, 1e3
    assert STRONG.continuous_stable
    assert STRONG.spectral_radius(h, "jacobi") > 1.3   # phi^2 + gamma^2 = 1.72
    assert STRONG.spectral_radius(h, "gauss-seidel") < 0.91  # |lambda| = phi
    cfg = MasterConfig(step=h, t_end=10.0, record=REC, output_limit=limit)
    jac = run_cosim(strong_system, cfg)
    assert not jac.success
    assert "diverged at t = " in jac.message and "exceeds output_limit = 1000" in jac.message
    assert jac.t_reached < 10.0
    n = len(jac.times) - 1
    assert n == jac.n_steps - 1  # the diverged point is not recorded
    np.testing.assert_allclose(jac.values(), STRONG.recursion((1.0, 0.0), h, n), rtol=1e-12,
                               atol=1e-14)
    assert np.max(np.abs(jac.values())) <= limit
    gs = run_cosim(strong_system, MasterConfig(step=h, t_end=10.0, record=REC,
                                               output_limit=limit, algorithm="gauss-seidel"))
    assert gs.success, gs.message
    np.testing.assert_allclose(gs.values(), STRONG.recursion((1.0, 0.0), h, 100, "gauss-seidel"),
                               rtol=1e-12, atol=1e-14)
    assert np.max(np.abs(gs.values()[-1])) < 1e-3


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_observed_threshold_matches_spectral_radius(strong_system, algorithm):
    """Below the predicted largest stable step the master's run decays, above it diverges;
    the observed growth per step equals rho(M)."""
    h_star = STRONG.largest_stable_step(algorithm)
    assert STRONG.spectral_radius(h_star, algorithm) == pytest.approx(1.0, abs=1e-8)
    # closed forms for a1 = a2 = 1, k1 = -k2 = 10, x = exp(-h): Jacobi rho^2 = x^2 +
    # 100 (1 - x)^2 = 1 at x = 99/101; Gauss-Seidel gamma = 1 + phi at x = 9/11
    expected = {"jacobi": np.log(101 / 99), "gauss-seidel": np.log(11 / 9)}[algorithm]
    assert h_star == pytest.approx(expected, rel=1e-8)
    for factor, stable in ((0.8, True), (1.25, False)):
        h = factor * h_star
        n = 4000  # enough for rho = 1.006 (Jacobi at 1.25 h*) to pass the output limit
        res = run_cosim(strong_system, MasterConfig(step=h, t_end=n * h, algorithm=algorithm,
                                                    record=REC, output_limit=1e6))
        assert res.success is stable, res.message
        rho = STRONG.spectral_radius(h, algorithm)
        assert (rho < 1) is stable
        window = res.values()[:400]  # before a decaying run underflows
        assert len(window) > 10
        assert observed_growth(window, skip=len(window) // 4) == pytest.approx(rho, rel=5e-3)


# --- recording --------------------------------------------------------------------------------

def test_recording_structured_array_and_csv(weak_system, tmp_path):
    res = run_cosim(weak_system, MasterConfig(step=0.05, t_end=2.0, record_every=4))
    # default: every output, of every type, in document order
    outputs = [f"{c}.{v.name}" for c in ("lag1", "lag2")
               for v in weak_system.components[c].variables.values() if v.causality == "output"]
    assert res.labels == tuple(outputs) and "lag1.y" in outputs
    assert res.data.dtype.names == ("time", *outputs)
    for name in outputs:
        var = weak_system.components[name[:4]].variables[name[5:]]
        assert res.data.dtype[name] == np.dtype(var.info.dtype)
    np.testing.assert_allclose(res.times, np.arange(11) * 0.2, rtol=0, atol=1e-15)
    path = res.to_csv(tmp_path / "out.csv")
    back = read_csv(path)
    assert list(back) == ["time", *outputs]
    np.testing.assert_array_equal(back["lag2.y"], res.value("lag2.y"))
    with pytest.raises(KeyError, match="was not recorded"):
        res.value("lag1.u")


def test_master_reuses_instances_with_reset(weak_system):
    cfg = MasterConfig(step=0.1, t_end=3.0, record=REC)
    with Master(weak_system, cfg) as master:
        first = master.run()
        second = master.run({"lag1.x0": 2.0})
        third = master.run()
    np.testing.assert_array_equal(first.values(), third.values())
    np.testing.assert_allclose(second.values(), WEAK.recursion((2.0, -0.5), 0.1, 30),
                               rtol=1e-14, atol=1e-16)


@pytest.mark.parametrize("kwargs, match", [
    (dict(step=0.0, t_end=1.0), "step = 0.0 s is invalid"),
    (dict(step=0.3, t_end=1.0), "step = 0.3 s is invalid .* valid range: an integer fraction"),
    (dict(step=0.1, t_end=1.0, algorithm="newton"), "algorithm = 'newton' is invalid"),
    (dict(step=0.1, t_end=1.0, error_control=-1.0), "error_control = -1.0"),
    (dict(step=0.1, t_end=0.0), "t_end = 0.0 s is invalid"),
])
def test_config_validation(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        MasterConfig(**kwargs)


def test_bad_record_and_override_names(weak_system):
    from building_sway.errors import SystemFileError

    with pytest.raises(SystemFileError, match=r"component 'lag1' \(LinearLag FMU|"
                                              r"component 'lag1' \(Probe FMU"):
        Master(weak_system, MasterConfig(step=0.1, t_end=1.0, record=("lag1.yy",)))
    with Master(weak_system, MasterConfig(step=0.1, t_end=1.0)) as master:
        with pytest.raises(ParameterError, match=r"parameter 'lag1.u': component 'lag1' has no "
                                                 r"parameter or unconnected input 'u'"):
            master.run({"lag1.u": 1.0})


# --- FMI statuses ---------------------------------------------------------------------------------

@pytest.mark.parametrize("status, name", [(3, "fmi2Error"), (4, "fmi2Fatal")])
def test_error_mid_run_stops_with_component_time_and_message(small_fmus, tmp_path, status, name):
    with probe_pair(small_fmus, tmp_path, fail_time=0.55, fail_status=status) as system:
        with Master(system, MasterConfig(step=0.1, t_end=2.0, record=REC)) as master:
            res = master.run()
            assert not res.success
            assert (f"component 'lag2' returned {name} in fmi2DoStep at t = 0.5 s" in res.message)
            assert "failing on purpose" in res.message  # the FMU's own log message
            assert res.t_reached == 0.5
            np.testing.assert_allclose(res.times, np.arange(6) * 0.1, rtol=0, atol=1e-15)
            # after the failure the master resets (error) or re-instantiates (fatal)
            again = master.run({"lag2.fail_time": 1e300})
            assert again.success, again.message
            np.testing.assert_allclose(again.values()[:6], res.values(), rtol=1e-15, atol=0)


def test_warning_is_logged_and_the_run_goes_on(small_fmus, tmp_path, caplog):
    with probe_pair(small_fmus, tmp_path, fail_time=0.55, fail_status=1) as system:
        with caplog.at_level(logging.WARNING, logger="building_sway.cosim"):
            res = run_cosim(system, MasterConfig(step=0.1, t_end=2.0, record=REC))
    assert res.success, res.message
    assert len(res.times) == 21
    assert any(w.startswith("lag2: fmi2Warning from fmi2DoStep at t = 0.5 s: warning on "
                            "purpose") for w in res.warnings)
    assert any("fmi2Warning from fmi2DoStep" in r.getMessage() for r in caplog.records)


def test_discard_without_rollback_stops(small_fmus, tmp_path):
    with probe_pair(small_fmus, tmp_path, max_step=0.025) as system:
        res = run_cosim(system, MasterConfig(step=0.1, t_end=1.0, record=REC))
    assert not res.success
    assert "component 'lag2' returned fmi2Discard in fmi2DoStep at t = 0 s" in res.message
    assert "rollback is off" in res.message
    assert len(res.times) == 1


def test_a_pythonfmu_discard_is_a_termination_request(small_fmus, tmp_path):
    """pythonfmu 0.7.0 answers fmi2GetBooleanStatus(fmi2Terminated) with true after any
    discarded step: FMI 2.0 reads that as the FMU asking to end the simulation, so the
    master stops there, successfully, even with rollback on (fmpy does the same)."""
    with probe_pair(small_fmus, tmp_path, "lag", max_step=0.025) as system:
        res = run_cosim(system, MasterConfig(step=0.1, t_end=1.0, record=REC, rollback=True))
    assert res.success and res.t_reached == pytest.approx(0.0)
    assert "component 'lag2' asked to end the simulation at t = 0 s" in res.message
    assert res.n_steps == 1 and res.times[-1] == pytest.approx(0.0)


@pytest.mark.parametrize("name", ["probe"])
def test_discard_is_retried_with_smaller_steps(small_fmus, tmp_path, name):
    """An FMU refusing steps longer than h/4: with rollback each step is redone as 4
    sub-steps, which gives exactly the run with step h/4."""
    with probe_pair(small_fmus, tmp_path, name, max_step=0.025) as system:
        res = run_cosim(system, MasterConfig(step=0.1, t_end=1.0, record=REC, rollback=True))
        fine = run_cosim(system, MasterConfig(step=0.025, t_end=1.0, record=REC,
                                              record_every=4))
    assert res.success, res.message
    assert res.n_rejected == 2 * 10  # 1 and 2 sub-steps discarded in each of 10 steps
    assert res.min_step == pytest.approx(0.025, rel=1e-12)
    assert any("retrying the step [0, 0.1] s as 4 sub-steps" in w for w in res.warnings)
    np.testing.assert_array_equal(res.values(), fine.values())


def test_error_control_does_not_keep_retrying_a_discarded_step(small_fmus, tmp_path):
    """An FMU refusing steps longer than 0.025 s under error control: the step is halved
    until the trial step of H = 0.025 s passes, and a discarded 2H is retried only every 32
    accepted steps (growing after every step would be rejected at every other one). The
    kept half steps give exactly the fixed run at H/2."""
    with probe_pair(small_fmus, tmp_path, "probe", max_step=0.025) as system:
        res = run_cosim(system, MasterConfig(step=0.1, t_end=2.0, record=REC,
                                             error_control=1e9))
        fine = run_cosim(system, MasterConfig(step=0.0125, t_end=2.0, record=REC,
                                              record_every=8))
    assert res.success, res.message
    assert res.n_steps == 80 and np.all(np.abs(res.accepted_steps[:, 1] - 0.025) < 1e-12)
    assert 2 <= res.n_rejected <= 2 + 80 // 32, res.n_rejected
    np.testing.assert_array_equal(res.values(), fine.values())


def test_discard_at_every_step_size_gives_up(small_fmus, tmp_path):
    with probe_pair(small_fmus, tmp_path, fail_time=0.55, fail_status=2) as system:
        res = run_cosim(system, MasterConfig(step=0.1, t_end=1.0, record=REC, rollback=True,
                                             max_halvings=4))
    assert not res.success
    assert "fmi2Discard" in res.message and "discarded even as 16 sub-steps" in res.message
    assert res.times[-1] == pytest.approx(0.5, abs=1e-15)


@pytest.mark.parametrize("name", ["lag_nostate", "probe_nostate"])
@pytest.mark.parametrize("kwargs", [dict(error_control=1e-6), dict(rollback=True),
                                    dict(error_control=1e-6, error_estimate="global")])
def test_rollback_refused_without_fmu_state(small_fmus, tmp_path, name, kwargs):
    path = write_pair_system(tmp_path / "n.ssp", small_fmus[name], WEAK)
    with load_system(path) as system:
        assert not system.components["lag1"].can_get_and_set_state
        with pytest.raises(ParameterError, match=r"needs rollback through the FMU state, but "
                                                 r"component 'lag1' .* does not support it "
                                                 r"\(canGetAndSetFMUstate is false\)"):
            Master(system, MasterConfig(step=0.1, t_end=1.0, **kwargs))
        # fixed steps without rollback are fine
        assert run_cosim(system, MasterConfig(step=0.1, t_end=1.0)).success


# --- error control --------------------------------------------------------------------------------

def test_error_control_reaches_tolerance_with_fewer_steps(small_fmus, tmp_path):
    """A fast transient (a1 = 20 /s) then slow decay (a2 = 0.5 /s): step doubling reaches
    the requested accuracy of the exact continuous solution with fewer FMU steps -- counting
    every trial and rejected step -- than the fixed step needing the same accuracy."""
    pair = LinearPair(a1=20.0, k1=1.0, a2=0.5, k2=-2.0)
    z0, t_end, out, requested = (1.0, 0.0), 10.0, 0.1, 1e-3
    path = write_pair_system(tmp_path / "ec.ssp", small_fmus["lag"], pair, x0=z0)
    with load_system(path) as system:
        res = run_cosim(system, MasterConfig(step=out, t_end=t_end, record=REC,
                                             error_control=1e-5, max_halvings=12))
    assert res.success, res.message
    exact = np.array([scipy.linalg.expm(pair.continuous_matrix * t) @ z0 for t in res.times])
    achieved = np.max(np.abs(res.values() - exact))
    assert achieved <= requested
    assert res.n_rejected > 0
    assert res.accepted_steps[:, 1].min() < 0.01 < res.accepted_steps[:, 1].max()
    # the coarsest fixed step h = out / 2^j reaching the same accuracy (closed form)
    h, n = pair.coarsest_step_within(z0, exact, out, achieved)
    per_fmu = res.n_fmu_steps / 2
    assert per_fmu < n / 5, (per_fmu, n)  # more than five times fewer FMU steps
