"""Frozen-time linear analysis (python-control) against exact linear results."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from analysis import linear
from analysis.stability import check_stability
from building_sway import model, sway
from building_sway.cli import main
from building_sway.errors import ParameterError
from building_sway.moments.linearization import equivalent_linearization
from building_sway.params import Parameters

P = Parameters()


def test_lyap_of_filter_block_equals_closed_form():
    for zf in (0.001, 0.01, 0.05):
        s = P.sway.__class__(filter_damping_ratio=zf)
        A, b = sway.filter_matrices(s)
        times = np.array([0.0])
        res = linear.frozen_covariance(times, A[None], b, ["v0", "v0_dot", "X"],
                                       outputs=("v0", "v0_dot", "X"))
        assert_allclose(res.covariances[0], sway.stationary_covariance(s), rtol=1e-10,
                        atol=1e-14)


def test_damp_of_a_linear_oscillator():
    w, z = 3.0, 0.07
    B = np.array([[0.0, 1.0], [-w * w, -2 * z * w]])
    fp = linear.frozen_poles(np.array([0.0, 1.0]), np.stack([B, B]), ["q1", "q1_dot"])
    assert_allclose(fp.wn, w, rtol=1e-12, atol=0)
    assert_allclose(fp.zeta, z, rtol=1e-12, atol=0)
    assert_allclose(fp.margin, z * w, rtol=1e-12, atol=0)


def test_h2_norm_squared_is_the_lyapunov_output_variance():
    rng = np.random.default_rng(4)
    n = 5
    M = rng.normal(size=(n, n))
    B = M - (np.abs(np.linalg.eigvals(M)).max() + 0.5) * np.eye(n)
    d = rng.normal(size=n)
    labels = ["q1", "a", "uM", "b", "c"]
    res = linear.frozen_covariance(np.array([0.0]), B[None], d, labels)
    assert_allclose(res.h2_squared[0], res.stationary[0, 0], rtol=1e-9, atol=0)
    # and the Lyapunov solution solves B P + P B^T + d d^T = 0
    Pm = res.covariances[0]
    assert_allclose(B @ Pm + Pm @ B.T + np.outer(d, d), 0, rtol=0, atol=1e-10)


def test_linear_fixed_length_poles_equal_modal_frequencies_and_damping():
    """Non-linear terms off, fixed length: the frozen poles of the 7-state system are the
    rope's omega_1 = sqrt(K_1), the car's omega_M, with damping zeta_r, zeta_M, and the filter's."""
    L = 90.0
    c = model.coefficients(P, L, 0.0, 0.0, filter_alpha=sway.filter_alpha(P.sway))
    D, S, KAP, GAM, EPS, B0, B1, B2, ETA, CM, KM, RHO = model.coefficient_offsets(1)[:12]
    for k in (KAP, GAM, EPS, ETA, RHO):
        c[k] = 0.0
    J = model.jacobian(np.zeros(7), c)
    fp = linear.frozen_poles(np.array([0.0]), J[None], model.state_labels(1))
    w1 = float(model.rope_frequencies(P, L, 0.0, 0.0)[0])
    wm = float(model.car_frequency(P, L))
    for group, w, z in (("rope", w1, 0.03), ("car", wm, 0.03),
                        ("filter", P.sway.omega0, P.sway.filter_damping_ratio)):
        k = [i for i in fp.select(group) if "real" not in fp.names[i]]
        assert len(k) == 2
        assert_allclose(fp.wn[0, k], w, rtol=1e-12, atol=0)
        assert_allclose(fp.zeta[0, k], z, rtol=1e-10, atol=0)
    k = [i for i, n in enumerate(fp.names) if n == "filter (real)"]
    assert_allclose(fp.poles[0, k].real, -sway.filter_alpha(P.sway), rtol=1e-12, atol=0)


@pytest.fixture(scope="module")
def el_run():
    return equivalent_linearization(P, dt_output=0.1, return_B=True)


def test_mode_tracking_keeps_identities_through_the_crossing(el_run):
    d = model.diffusion(1, sway.filter_alpha(P.sway), P.sway.spectral_level)
    fp, cov = linear.analyze_moment_result(el_run, d)
    assert fp.names == ["rope 1 (+)", "rope 1 (-)", "car (+)", "car (-)", "filter (+)",
                        "filter (-)", "filter (real)"]
    A, _ = sway.filter_matrices(P.sway)
    exact = np.sort_complex(np.linalg.eigvals(A))
    filt = fp.select("filter")
    # the filter block of B is constant (Eq. 5.1): its curves must be constant, everywhere,
    # including at 37.5 s where the rope's frequency passes the filter's and later crosses it
    for k in filt:
        assert_allclose(fp.poles[:, k], fp.poles[0, k], rtol=1e-9, atol=1e-12)
    assert_allclose(np.sort_complex(fp.poles[0, filt]), exact, rtol=1e-10, atol=0)
    rope = fp.select("rope")
    f_rope = fp.wn[:, rope[0]] / (2 * math.pi)
    i_c = np.searchsorted(fp.times, 37.5)
    assert abs(f_rope[i_c] - 0.25) < 0.05  # the rope mode is near 0.25 Hz at the crossing
    # continuous in time: frequency steps below 3 % and damping steps below 0.002 per 0.1 s,
    # except at the profile's switch at 3.5 s, where the tension, hence the frequency, jumps
    # (a goes from 1 to 0 m/s^2); a swap with the filter curve would jump the damping by
    # about 0.02 (zeta_f = 0.01 against about 0.03) and break the filter constancy above
    jumps = np.abs(np.diff(f_rope)) / f_rope[1:]
    at_switch = np.isclose(fp.times[1:], 3.5)
    assert jumps[~at_switch].max() < 0.03 and jumps[at_switch].max() < 0.04
    assert np.abs(np.diff(fp.zeta[:, rope[0]])).max() < 0.002
    assert np.all(fp.poles[:, rope[0]].imag > 0)
    # Lyapunov vs transient: q1 stationary variance is the H2 norm squared at all times
    assert_allclose(cov.h2_squared, cov.stationary[:, 0], rtol=1e-8, atol=1e-15)
    assert cov.transient.shape == cov.stationary.shape


def test_bad_input(el_run):
    d = model.diffusion(1, 0.5, 0.01)
    with pytest.raises(ParameterError, match="outside the solution"):
        linear.analyze_moment_result(el_run, d, times=[70.0])
    with pytest.raises(ParameterError, match="outputs is empty"):
        linear.frozen_covariance(el_run.times[:2], el_run.B[:2], d, el_run.labels, outputs=())
    bad = el_run.B[:3].copy()
    bad[1, 0, 0] = np.nan
    with pytest.raises(ParameterError, match="not finite at t = "):
        linear.frozen_poles(el_run.times[:3], bad, el_run.labels)
    singular = np.zeros((1, 7, 7))
    with pytest.raises(ParameterError, match="singular"):
        linear.frozen_covariance(np.array([0.0]), singular, d, el_run.labels)
    with pytest.raises(ParameterError, match="not a state"):
        linear.output_matrix(el_run.labels, ["q7"])


def test_stability_check_passes_on_the_papers_case():
    rep = check_stability(P, dt=0.5)
    assert rep.passed
    text = rep.summary()
    assert "el: PASS" in text and "det: PASS" in text and "minimum damping ratio" in text


@pytest.mark.slow
def test_stability_check_fails_for_negative_damping_and_names_the_interval():
    # negative rope damping (through the test seam, since the parameters forbid it)
    o = model.coefficient_offsets(1)
    flip = np.ones(model.n_coefficients(1))
    flip[o[0]] = -1.0
    rep = check_stability(P, dt=0.5, coefficient_hook=lambda t, c: c * flip)
    assert not rep.passed
    for c in rep.checks:
        assert c.unstable and c.unstable[0][0] == 0.0
    assert "unstable (a pole with Re >= 0) for t in [0.00, " in rep.summary()


def test_stability_cli(tmp_path, capsys):
    out = tmp_path / "s.csv"
    assert main(["stability", "--dt", "1", "--output", str(out)]) == 0
    text = capsys.readouterr().out
    assert "minimum damping ratio" in text and out.exists()
    # zero rope damping: the rope poles sit on the imaginary axis and the damping is below
    # the threshold: the check fails with exit code 1 and names the interval
    assert main(["stability", "--dt", "1", "--set", "zeta_r=0", "--output", str(out)]) == 1
    text = capsys.readouterr().out
    assert "FAIL" in text and "damping below 0.01 for t in [0.00," in text


@pytest.mark.slow
def test_stability_sweep_returns_the_minimum_margin_per_point():
    from analysis.stability import stability_sweep

    rows = stability_sweep(P, {"V": [2.0, 3.5], "zeta_r": [0.01, 0.03]}, dt=2.0, system="det")
    assert [(r["V"], r["zeta_r"]) for r in rows] == [(2.0, 0.01), (2.0, 0.03), (3.5, 0.01),
                                                    (3.5, 0.03)]
    for r in rows:
        assert r["min_margin"] > 0 and 0 < r["min_damping"] < 1
    # more rope damping, more margin; the worst rope/car damping can't exceed zeta_r's
    # neighbourhood when zeta_r is the smaller of the two modal ratios
    assert rows[1]["min_margin"] > rows[0]["min_margin"]
    assert rows[0]["min_damping"] < 0.015
    with pytest.raises(ValueError, match="unknown parameter"):
        stability_sweep(P, {"nope": [1.0]})
