"""Deterministic solver: convergence, restarts at breakpoints, exact linear response."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import solve_ivp

from building_sway import model
from building_sway.deterministic import DEFAULT_ATOL, DEFAULT_RTOL, solve_deterministic
from building_sway.errors import ParameterError
from building_sway.frequencies import crossing
from building_sway.params import Parameters
from building_sway.profile import TravelProfile

P = Parameters()


@pytest.fixture(scope="module")
def paper_case():
    return solve_deterministic(P)


@pytest.mark.slow
def test_default_tolerance_is_converged(paper_case):
    """Halving the tolerances changes q by less than 1e-8 m (the solver's stated accuracy)."""
    half = solve_deterministic(P, rtol=DEFAULT_RTOL / 2, atol=DEFAULT_ATOL / 2)
    assert paper_case.success and half.success
    assert np.max(np.abs(half.value("q1") - paper_case.value("q1"))) < 1e-8
    assert np.max(np.abs(half.value("uM") - paper_case.value("uM"))) < 1e-9


@pytest.mark.slow
def test_independent_implicit_integrator_with_restarts_agrees():
    """Radau with the analytic Jacobian, restarted by hand at each breakpoint, on the numpy
    (not compiled) model core: the same trajectory to 1e-7 m over the first 8 s, which
    include the switch at 3.5 s."""
    prof = TravelProfile(P.profile)
    sw = P.sway
    t_out = np.linspace(0.0, 8.0, 161)
    res = solve_deterministic(P, times=t_out)

    def u(t):
        return np.array(model.harmonic_sway(sw.sway_amplitude, sw.omega0, 0.0, t)[:3])

    x = np.zeros(4)
    ref = [x]
    for seg, a_t, b_t in prof.intervals(0.0, 8.0):
        def coef(t):
            return model.coefficients(P, *prof.evaluate_segment(seg, t))

        sel = t_out[(t_out > a_t) & (t_out <= b_t)]
        sol = solve_ivp(lambda t, y: model.mechanical_drift(y, u(t), coef(t)), (a_t, b_t), x,
                        method="Radau", rtol=1e-11, atol=1e-13, t_eval=sel,
                        jac=lambda t, y: model.mechanical_jacobian(y, u(t), coef(t))[0])
        ref.extend(sol.y.T)
        x = sol.y[:, -1]
    ref = np.array(ref)
    assert_allclose(res.states, ref, rtol=0, atol=1e-7)


def test_response_is_smooth_and_resonates_after_the_crossing(paper_case):
    t, q, qd = paper_case.times, paper_case.value("q1"), paper_case.value("q1_dot")
    assert np.all(np.isfinite(paper_case.states))
    # smooth: q_dot is the derivative of q (central differences on the 0.05 s grid)
    assert np.max(np.abs(np.gradient(q, t)[1:-1] - qd[1:-1])) < 0.02 * np.max(np.abs(qd))
    t_c, _ = crossing(P)
    before, after = np.abs(q[t < t_c]).max(), np.abs(q[t >= t_c]).max()
    assert after > 1.8 * before
    um = paper_case.value("uM")
    assert np.abs(um[t >= t_c]).max() > 2 * np.abs(um[t < t_c]).max()


def _linear_hook(L):
    """Coefficients frozen at length L, at rest, with every non-linear block zeroed."""
    c = model.coefficients(P, L, 0.0, 0.0)
    o = model.coefficient_offsets(1)
    D, S, KAP, GAM, EPS, B0, B1, B2, ETA, CM, KM, RHO = o[:12]
    for k in (KAP, GAM, EPS, ETA, RHO):
        c[k] = 0.0
    return (lambda t, coef: c), c


def test_small_amplitude_fixed_length_exact_forced_response():
    """Non-linear terms off, fixed length: q'' + 2 zeta w q' + w^2 q = (beta0 - beta2 W^2) A sin Wt
    from rest, whose exact solution is steady state plus decaying transient."""
    L = 100.0
    hook, c = _linear_hook(L)
    res = solve_deterministic(P, t_end=20.0, dt_output=0.05, coefficient_hook=hook)
    w = math.sqrt(c[1])
    z = P.rope.rope_damping_ratio
    A, W = P.sway.sway_amplitude, P.sway.omega0
    b0, b2 = c[5], c[7]
    F0 = (b0 - b2 * W ** 2) * A
    den = (w ** 2 - W ** 2) ** 2 + (2 * z * w * W) ** 2
    t = res.times
    qp = F0 * ((w ** 2 - W ** 2) * np.sin(W * t) - 2 * z * w * W * np.cos(W * t)) / den
    qp0 = F0 * (-2 * z * w * W) / den
    qpd0 = F0 * (w ** 2 - W ** 2) * W / den
    wd = w * math.sqrt(1 - z * z)
    c1 = -qp0
    c2 = (z * w * c1 - qpd0) / wd
    q = qp + np.exp(-z * w * t) * (c1 * np.cos(wd * t) + c2 * np.sin(wd * t))
    assert_allclose(res.value("q1"), q, rtol=0, atol=1e-9)
    assert np.all(res.value("uM") == 0.0)


def test_coefficient_hook_is_given_the_time():
    """``hook(t, coef)``: the time of each evaluation, inside the run."""
    seen = []

    def hook(t, coef):
        seen.append(t)
        return coef

    ref = solve_deterministic(P, t_end=2.0, dt_output=0.5)
    res = solve_deterministic(P, t_end=2.0, dt_output=0.5, coefficient_hook=hook)
    assert len(seen) == res.n_rhs and 0.0 <= min(seen) and max(seen) == 2.0
    assert_allclose(res.states, ref.states, rtol=0, atol=1e-12)


def test_n_modes_run():
    res = solve_deterministic(P.replace(n_modes=2), t_end=10.0, dt_output=0.1)
    assert res.success and res.states.shape == (101, 6)
    assert res.labels == ["q1", "q2", "q1_dot", "q2_dot", "uM", "uM_dot"]
    # mode 2 is forced (beta2 != 0) and coupled; its amplitude stays far below mode 1's
    assert 0 < np.abs(res.value("q2")).max() < np.abs(res.value("q1")).max()


def test_divergence_is_reported_not_hidden():
    res = solve_deterministic(P, t_end=5.0, x0=[1e8, 0.0, 0.0, 0.0])
    assert not res.success and "near t = 0 s" in res.message
    # negative damping: the response grows until it crosses the state limit
    unstable = lambda t, c: c * np.where(np.arange(c.size) == 0, -30.0, 1.0)  # noqa: E731
    res = solve_deterministic(P, t_end=60.0, coefficient_hook=unstable, state_limit=10.0)
    assert not res.success and "exceeded state_limit" in res.message
    assert np.all(np.isnan(res.states[res.times > float(res.message.split("near t = ")[1].split(" s")[0])]))
    res = solve_deterministic(P, t_end=5.0, max_evaluations=500)
    assert not res.success and "500 right-hand-side evaluations" in res.message
    # an extreme car mass: scipy gives up before the first output time (sol.t is then a
    # list, which raised AttributeError); reported as a divergence with scipy's reason
    res = solve_deterministic(P.replace(car_mass=1e308), t_end=1.0)
    assert not res.success and "diverged in [0, 1] s near t = 0 s" in res.message
    assert "step size" in res.message


@pytest.mark.parametrize("kw,text", [
    (dict(t_end=0.0), "t_end"), (dict(t_end=math.nan), "t_end"),
    (dict(dt_output=-0.1), "dt_output"), (dict(dt_output=100.0), "dt_output"),
    (dict(rtol=0.0), "rtol"), (dict(atol=math.inf), "atol"),
    (dict(x0=[0.0, 0.0]), "x0"), (dict(times=[0.0, 2.0, 1.0]), "times"),
    (dict(times=[-1.0, 1.0]), r"times = .* is invalid \(times\[0\] = -1.0\); valid range: .* >= 0"),
    (dict(times=[0.0, math.nan, 1.0]), "times"),
])
def test_bad_input(kw, text):
    with pytest.raises(ParameterError, match=text):
        solve_deterministic(P, **kw)
