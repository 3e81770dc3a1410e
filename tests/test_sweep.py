"""Design quantities and sweeps (building_sway.ensemble.sweep), the design report (analysis.design_report).

Exact checks: the mid-span maps against the model's displacement and its time derivative,
Rice's formula against its closed form and against direct integration of the joint
density, the per-path Monte Carlo against the engine's statistics. Statistical checks use a
fixed seed and 4 standard errors: the Monte Carlo sweep's exceedance probability against an
independent count (a separate numpy RK4 integration on other random numbers). The sweep on
a local Dask cluster (2 worker processes, shared by the module) must equal the in-process
sweep bit for bit.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import quad
from scipy.stats import multivariate_normal

from building_sway import model, sway
from building_sway.montecarlo import engine as mc
from building_sway.ensemble import runs as parallel, sweep
from building_sway.errors import ParameterError
from building_sway.params import Parameters
from building_sway.profile import TravelProfile
from building_sway.results import read_csv
from building_sway.ensemble.resultstore import MANIFEST, ResultStoreError
from building_sway.montecarlo.stats import RunningMoments

P0 = Parameters()
ST = mc.MonteCarloSettings()  # the paper's case: every 1/28 s to 60 s
CLEARANCE = 2.0  # m: P(|v_mid| > C) is about 0.45 for the paper's case
K_SE = 4.0


@pytest.fixture(scope="module")
def dask_backend():
    backend = parallel.DaskBackend.local(2)  # LocalCluster(2 workers, 1 thread, processes)
    try:
        yield backend
    finally:
        backend.close()


@pytest.fixture
def cli_main():
    """``building_sway.cli`` (which registers this module's commands)."""
    from building_sway.cli import main

    return main


# --- axes -----------------------------------------------------------------------------------
def test_parse_axis_names_symbols_and_integers():
    ax = sweep.parse_axis("V=2:6:9")
    assert ax.name == "travel_speed" and ax.values == tuple(np.linspace(2, 6, 9))
    assert sweep.parse_axis("sway_frequency_hz = 0.15:0.35:3").values == (0.15, 0.25, 0.35)
    assert sweep.parse_axis("N=1:3:3").values == (1, 2, 3)
    assert sweep.parse_axis("M=500:500:1").values == (500.0,)


@pytest.mark.parametrize("text, message", [
    ("V", "is malformed; expected NAME=START:STOP:COUNT"),
    ("V=2:6", "is malformed"),
    ("V=2:6:9:1", "is malformed"),
    ("V=a:6:9", "START and STOP must be numbers"),
    ("V=2:inf:9", "must be finite"),
    ("V=2:6:x", "COUNT = 'x' is not an integer"),
    ("V=2:6:2.5", "COUNT = '2.5' is not an integer"),
    ("V=2:6:0", "COUNT = 0 is invalid"),
    ("V=2:6:1", "COUNT = 1 needs START = STOP"),
    ("speed=2:6:9", "unknown parameter 'speed'; known names: building_height"),
    ("profile_kind=1:2:2", "profile_kind is not numeric"),
    ("N=1:2:3", "integer parameter but the range gives non-integer values"),
])
def test_parse_axis_errors_name_the_problem(text, message):
    with pytest.raises(ParameterError, match=None) as err:
        sweep.parse_axis(text)
    assert message in str(err.value)


def test_sweep_points_order_and_invalid_points():
    axes = [sweep.parse_axis("V=2:3:2"), sweep.parse_axis("M=400:600:3")]
    pts = sweep.sweep_points(P0, axes)
    assert [(p.profile.travel_speed, p.rope.car_mass) for p in pts] == [
        (2, 400), (2, 500), (2, 600), (3, 400), (3, 500), (3, 600)]
    with pytest.raises(ParameterError, match=r"sweep point travel_speed = 20: travel_speed"):
        sweep.sweep_points(P0, [sweep.parse_axis("V=2:20:2")])
    with pytest.raises(ParameterError, match="swept twice"):
        sweep.sweep_points(P0, [sweep.parse_axis("V=2:3:2"), sweep.parse_axis("travel_speed="
                                                                                 "2:3:2")])


# --- the mid-span displacement and Rice's formula -------------------------------------------
@pytest.mark.parametrize("shape, n_modes", [("cubic", 1), ("paper", 2), ("cantilever", 3)])
def test_mid_span_maps_are_v_mid_and_its_time_derivative(shape, n_modes):
    params = P0.replace(sway_shape=shape, n_modes=n_modes)
    t = np.linspace(4.0, 50.0, 40001)  # cruise at V = 3.5 m/s (smooth L(t))
    n = n_modes
    y = np.zeros((t.size, model.state_size(n)))
    for r in range(n):  # a smooth synthetic path and its exact derivative
        y[:, r] = np.sin((r + 1) * t)
        y[:, n + r] = (r + 1) * np.cos((r + 1) * t)
    y[:, 2 * n + 2], y[:, 2 * n + 3] = 0.3 * np.cos(0.7 * t), -0.21 * np.sin(0.7 * t)
    a, b, L = sweep.mid_span_maps(params, t)
    v = np.einsum("ti,ti->t", a, y)
    assert_allclose(v, model.mid_span_displacement(params, y[:, :n], y[:, 2 * n + 2], L),
                    rtol=1e-13, atol=1e-13)
    dv = np.einsum("ti,ti->t", b, y)
    fd = np.gradient(v, t, edge_order=2)
    assert_allclose(dv[5:-5], fd[5:-5], rtol=0, atol=2e-5)
    # the slow term c'(t) v0 is resolved: without it the derivative is off by more
    b_no = b.copy()
    b_no[:, 2 * n + 2] = 0.0
    assert np.max(np.abs(np.einsum("ti,ti->t", b_no, y) - fd)[5:-5]) > 1e-4


def test_rice_rate_stationary_closed_form():
    s, sd = 0.7, 2.1
    u = np.array([0.0, 0.5, 1.7])
    got = np.array([sweep.upcrossing_rate(level, 0.0, s, 0.0, sd, 0.0) for level in u])
    assert_allclose(got, sd / s / (2 * np.pi) * np.exp(-u ** 2 / (2 * s ** 2)), rtol=1e-13,
                    atol=0)


def test_rice_rate_against_the_joint_density():
    m, s, dm, ds, rho, level = 0.3, 0.8, -0.4, 1.6, 0.55, 1.1
    cov = [[s * s, rho * s * ds], [rho * s * ds, ds * ds]]
    dens = multivariate_normal([m, dm], cov)
    exact, _ = quad(lambda xd: xd * dens.pdf([level, xd]), 0.0, np.inf, epsabs=1e-13)
    assert_allclose(sweep.upcrossing_rate(level, m, s, dm, ds, rho), exact, rtol=1e-9, atol=0)
    assert sweep.upcrossing_rate(level, m, 0.0, dm, ds, rho) == 0.0  # deterministic
    # perfectly correlated: x' given x is deterministic, the rate is phi/s * max(mu_c, 0)
    z = (level - m) / s
    assert_allclose(sweep.upcrossing_rate(level, m, s, dm, ds, 1.0),
                    np.exp(-z * z / 2) / (s * math.sqrt(2 * math.pi)) * max(dm + ds * z, 0),
                    rtol=1e-13, atol=0)


# --- Monte Carlo paths ----------------------------------------------------------------------
def test_simulate_paths_are_the_engines_samples():
    st = mc.MonteCarloSettings(t_end=5.0, block_size=16)
    system = mc.building_system(P0, st)
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(5, spawn_key=(2,))))
    paths, diverged = mc.simulate_paths(system, rng, 16)
    assert paths.shape == (16, st.times.size, 7) and not diverged.any()
    engine = mc.simulate_blocks(system, [2], seed=5, n_samples=48).moments.result()
    mine = RunningMoments.from_samples(paths)
    assert_allclose(mine.mean, engine.mean, rtol=1e-12, atol=1e-15)
    assert_allclose(mine.variance, engine.variance, rtol=1e-10, atol=1e-20)
    with pytest.raises(ParameterError, match="n_paths"):
        mc.simulate_paths(system, rng, 0)


def test_path_chunks_merge_exactly_and_match_the_engine():
    st = mc.MonteCarloSettings(t_end=10.0, block_size=16)
    whole = sweep.path_chunk(P0, range(6), seed=2, n_samples=90, settings=st)
    parts = sweep.path_chunk(P0, [4, 5, 0], seed=2, n_samples=90, settings=st)
    parts.merge(sweep.path_chunk(P0, [2, 1, 3], seed=2, n_samples=90, settings=st))
    a = sweep.mc_response(whole, P0, seed=2, n_samples=90, settings=st)
    b = sweep.mc_response(parts, P0, seed=2, n_samples=90, settings=st)
    assert np.array_equal(a.maxima, b.maxima) and np.array_equal(a.var, b.var)
    assert np.array_equal(a.envelope.mean_v, b.envelope.mean_v)
    ref = mc.run_montecarlo(P0, n_samples=90, seed=2, t_end=10.0, block_size=16,
                            progress=False)
    k = ref.index("uM")
    assert_allclose(a.envelope.mean_u, ref.means[:, k], rtol=1e-12, atol=1e-18)
    assert_allclose(a.var[:, 1], ref.variances[:, k], rtol=1e-9, atol=1e-22)


def _independent_maxima(params, n_paths, rng, dt=ST.dt, t_end=ST.t_end):
    """max_t |v_mid| of ``n_paths`` paths by a separate numpy RK4 integration (vectorised over
    paths) driven by ``sway.sample_paths`` on the half-step grid: the scheme of the engine,
    none of its code or random numbers."""
    n_steps = int(round(t_end / dt))
    alpha = sway.filter_alpha(params.sway)
    z = sway.sample_paths(params.sway, np.arange(2 * n_steps + 1) * dt / 2, n_paths, rng,
                          alpha=alpha)
    amat, _ = sway.filter_matrices(params.sway, alpha)
    u = np.concatenate([z[..., :2], (z @ amat[1])[..., None]], axis=-1)  # v0, v0', v0''
    prof = TravelProfile(params.profile)
    coef = []
    for offset, side in ((0.0, "right"), (0.5, "right"), (1.0, "left")):
        t = (np.arange(n_steps) + offset) * dt
        for tb in prof.breakpoints:
            t[np.abs(t - tb) <= 1e-9 * dt] = tb
        coef.append(model.coefficients(params, *prof.evaluate(t, side=side),
                                       filter_alpha=alpha))
    L = prof.length(np.arange(n_steps + 1) * dt)
    x = np.zeros((n_paths, 4))
    vmax = np.abs(model.mid_span_displacement(params, x[:, :1], z[:, 0, 0], L[0]))
    f = model.mechanical_drift
    for k in range(n_steps):
        u1, u2, u4 = u[:, 2 * k], u[:, 2 * k + 1], u[:, 2 * k + 2]
        k1 = f(x, u1, coef[0][k])
        k2 = f(x + 0.5 * dt * k1, u2, coef[1][k])
        k3 = f(x + 0.5 * dt * k2, u2, coef[1][k])
        k4 = f(x + dt * k3, u4, coef[2][k])
        x = x + dt / 6.0 * (k1 + 2.0 * (k2 + k3) + k4)
        v = model.mid_span_displacement(params, x[:, :1], z[:, 2 * k + 2, 0], L[k + 1])
        vmax = np.maximum(vmax, np.abs(v))
    return vmax


@pytest.mark.slow
def test_exceedance_probability_against_an_independent_count():
    res = sweep.run_sweep(P0, [sweep.parse_axis("V=3.5:3.5:1")], clearance=CLEARANCE,
                          method="both", n_samples=1000, seed=11)
    p, se = res.columns["p_exceed_mc"][0], res.columns["se_p_exceed_mc"][0]
    assert 0.1 < p < 0.9
    # the sweep's count equals the count over the explicit paths of its seeds (point 0)
    system = mc.building_system(P0, ST)
    a, _, _ = sweep.mid_span_maps(P0, ST.times)
    exceed = 0
    for block in range(16):
        rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(11, spawn_key=(0,
                                                                                        block))))
        paths, _ = mc.simulate_paths(system, rng, min(64, 1000 - 64 * block))
        exceed += int(np.sum(np.abs(np.einsum("pti,ti->pt", paths, a)).max(axis=1) > CLEARANCE))
    assert p == exceed / 1000
    # an independent Monte Carlo count: other code, other random numbers
    vmax = _independent_maxima(P0, 1000, np.random.default_rng(20190611))
    q = float(np.mean(vmax > CLEARANCE))
    se_q = math.sqrt(q * (1 - q) / vmax.size)
    assert abs(p - q) <= K_SE * math.hypot(se, se_q), (p, se, q, se_q)
    # the EL columns are there; EL + Rice is conservative here (crossings come in clumps)
    assert res.columns["p_exceed_el"][0] > p > res.columns["p_exceed_lower_el"][0]


# --- sweeps on back-ends, resumed -------------------------------------------------------------
AXES2 = ("V=3:4:2", "f0=0.2:0.3:3")


def _sweep(**kw):
    axes = [sweep.parse_axis(t) for t in kw.pop("axes", AXES2)]
    kw = {"clearance": CLEARANCE, "method": "el", **kw}
    return sweep.run_sweep(P0, axes, **kw)


def _same_columns(a, b):
    assert list(a.columns) == list(b.columns)
    for k in a.columns:
        assert np.array_equal(a.columns[k], b.columns[k], equal_nan=True), k


@pytest.mark.slow
def test_sweep_on_dask_is_identical_to_in_process(dask_backend):
    local = _sweep()
    _same_columns(local, _sweep(backend=dask_backend, points_per_chunk=1))
    assert local.grid("p_exceed_el").shape == (2, 3)
    assert np.array_equal(local.grid("travel_speed")[:, 0], [3.0, 4.0])
    mc_kw = dict(axes=("M=450:550:2",), method="mc", n_samples=200, seed=5)
    _same_columns(_sweep(**mc_kw), _sweep(backend=dask_backend, **mc_kw))


def test_interrupted_sweep_resumes_identically(tmp_path):
    folder = tmp_path / "sweep"

    class Stop(Exception):
        pass

    def stop_after_two(done, total):
        if done == 2:
            raise Stop

    with pytest.raises(Stop):
        _sweep(results=folder, points_per_chunk=1, progress=stop_after_two)
    assert json.loads((folder / MANIFEST).read_text())["n_done"] == 2
    out = _sweep(results=folder, resume=True)
    assert len(out.run.reused) == 2 and len(out.run.computed) == 4
    _same_columns(out, _sweep())
    with pytest.raises(ResultStoreError, match=r"identity\.axes = \[\[.travel_speed"):
        _sweep(results=folder, resume=True, axes=("V=3:4:2", "f0=0.2:0.3:4"))
    with pytest.raises(ResultStoreError, match="clearance = 2.0 in the directory, 2.5"):
        _sweep(results=folder, resume=True, clearance=2.5)


# --- commands ---------------------------------------------------------------------------------
@pytest.mark.slow
def test_sweep_command_table_and_heat_maps(tmp_path, cli_main, capsys):
    out = tmp_path / "sw"
    code = cli_main(["sweep", "--param", "V=3:4:2", "--param", "f0=0.2:0.3:3", "--clearance",
                     "2", "--out", str(out), "--progress", "off"])
    assert code == 0, capsys.readouterr().err
    cols = read_csv(out / "sweep.csv")
    assert len(cols["point"]) == 6
    assert list(cols)[:4] == ["point", "travel_speed", "sway_frequency_hz", "clearance"]
    for name in ("p_exceed_el", "expected_crossings_el", "peak_sd_v_mid_el",
                 "t_peak_sd_v_mid_el", "L_peak_sd_v_mid_el", "peak_abs_mean_uM_el",
                 "t_resonance", "L_resonance"):
        assert name in cols and np.all(np.isfinite(cols[name])), name
    assert (out / "p_exceed_el.png").stat().st_size > 10_000
    assert (out / "peak_sd_v_mid_el.png").exists()
    code = cli_main(["sweep", "--param", "M=450:550:2", "--clearance", "2", "--method", "both",
                     "--samples", "100", "--out", str(tmp_path / "one"), "--progress", "off"])
    assert code == 0 and (tmp_path / "one" / "p_exceed.png").exists()


@pytest.mark.parametrize("args, message", [
    (["--param", "V=2:6"], "--param 'V=2:6' is malformed"),
    (["--param", "speed=2:6:3"], "unknown parameter 'speed'"),
    (["--param", "V=2:6:3", "--clearance", "-1"], "clearance = -1.0 m is invalid"),
    (["--param", "V=2:6:3", "--samples", "x", "--method", "mc"], "samples = 'x' is invalid"),
    ([], "sweep needs at least one --param"),
])
def test_sweep_command_bad_input_is_one_line(args, message, tmp_path, cli_main, capsys):
    if "--clearance" not in args:
        args = args + ["--clearance", "2"]
    code = cli_main(["sweep", "--out", str(tmp_path), *args])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and message in err, err


@pytest.mark.slow
def test_report_command_on_the_paper_case(tmp_path, cli_main, capsys):
    out = tmp_path / "rep"
    code = cli_main(["report", "--clearance", "2", "--samples", "500", "--out", str(out),
                     "--progress", "off"])
    stdout, err = capsys.readouterr()
    assert code == 0, err
    text = (out / "report.md").read_text()
    for needle in ("## 1. Inputs", "## 2. Resonance passage", "t = 37.57 s", "L = 132.9 m",
                   "## 3. Response envelopes", "## 4. Exceedance of the clearance",
                   "EL + Rice's formula", "## 5. Methods and their limits",
                   "EL misses Var[v_mid] after the resonance passage", "building-sway report"):
        assert needle in text, needle
    for png in ("frequencies", "envelopes", "variances", "exceedance"):
        assert (out / f"{png}.png").stat().st_size > 10_000
    cols = read_csv(out / "envelopes.csv")
    assert {"sd_v_mid_el", "sd_v_mid_mc", "mean_uM_mc"} <= set(cols)
    assert "P(|v_mid| > 2 m) = " in stdout
