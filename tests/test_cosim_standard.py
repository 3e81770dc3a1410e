"""The standard building-sway system (BuildingSway -> CableCar) through the master: the SSP
file, libcosimpy on the same file, the in-process deterministic solver, rollback through
the FMUs' states, and the command-line commands."""

from __future__ import annotations

import os
import zipfile

import numpy as np
import pytest

from building_sway.cosim.master import Master, MasterConfig, run_cosim
from building_sway.cosim.standard import SWAY_SIGNALS, write_standard_system
from building_sway.cosim.system import load_system
from building_sway.deterministic import solve_deterministic
from building_sway.errors import IntegrationError, ParameterError, SystemFileError
from building_sway.params import Parameters
from building_sway.results import read_csv
from test_cosim_helpers import cosim_parser, real_fmus  # noqa: F401

pytestmark = pytest.mark.fmu

H = 0.01
T_END = 60.0  # passes the resonance omega_1 = Omega0 at t = 37.6 s


@pytest.fixture(scope="module")
def harmonic_ssp(real_fmus, tmp_path_factory):
    return write_standard_system(tmp_path_factory.mktemp("std") / "harmonic.ssp",
                                 fmus=real_fmus, params=Parameters().replace(car_mass=550.0))


@pytest.fixture(scope="module")
def harmonic_run(harmonic_ssp):
    """The master's Jacobi run, 0-60 s, step 0.01 s, every output recorded."""
    with load_system(harmonic_ssp) as system:
        res = run_cosim(system, MasterConfig(step=H, t_end=T_END))
    assert res.success, res.message
    return res


def test_standard_system_file(harmonic_ssp):
    import fmpy.ssp
    from lxml import etree

    with zipfile.ZipFile(harmonic_ssp) as z:
        names = set(z.namelist())
        xml = z.read("SystemStructure.ssd")
    assert names == {"SystemStructure.ssd", "resources/BuildingSway.fmu",
                     "resources/CableCar.fmu"}
    schema = etree.XMLSchema(file=os.path.join(os.path.dirname(fmpy.ssp.__file__), "schema",
                                               "SystemStructureDescription.xsd"))
    assert schema.validate(etree.fromstring(xml)), schema.error_log
    with load_system(harmonic_ssp) as system:
        assert list(system.components) == ["building", "car"]
        assert [c.label for c in system.couplings] == [f"building.{s} -> car.{s}"
                                                       for s in SWAY_SIGNALS]
        assert system.order == ("building", "car") and system.cycles == ()
        car = system.components["car"].parameters
        assert car["car_mass"].value == 550.0 and car["n_modes"].value == 1
        building = system.components["building"].parameters
        assert building["mode"].value == "harmonic" and building["seed"].value == 0
        assert system.description.step == H and system.description.stop_time == T_END


@pytest.mark.slow
def test_master_equals_libcosimpy(harmonic_ssp, harmonic_run):
    """libcosim's fixed-step (Jacobi) algorithm on the same .ssp: equal to round-off."""
    pytest.importorskip("libcosimpy")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_ssp_file(str(harmonic_ssp), step_size=round(H * 1e9))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    slaves = {name: execution.slave_index_from_instance_name(name) for name in ("building", "car")}
    refs = {name: {v.name.decode(): v.reference for v in execution.slave_variables(i)}
            for name, i in slaves.items()}
    names = harmonic_run.labels
    osp = np.empty((round(T_END / H), len(names)))
    for k in range(osp.shape[0]):
        assert execution.step()
        for j, qualified in enumerate(names):
            comp, var = qualified.split(".")
            osp[k, j] = observer.last_real_values(slaves[comp], [refs[comp][var]])[0]
    ours = harmonic_run.values()[1:]
    assert np.max(np.abs(ours[:, names.index("car.q1")])) > 1.0  # through the resonance
    scale = np.max(np.abs(ours), axis=0)
    np.testing.assert_allclose(ours, osp, rtol=0, atol=1e-12 * float(np.max(scale)))
    np.testing.assert_allclose(ours / scale, osp / scale, rtol=0, atol=1e-12)


def test_harmonic_matches_deterministic_solver(harmonic_run):
    params = Parameters().replace(car_mass=550.0)
    ref = solve_deterministic(params, times=harmonic_run.times, rtol=1e-11, atol=1e-13)
    assert ref.success, ref.message
    err_q = np.max(np.abs(harmonic_run.value("car.q1") - ref.value("q1")))
    err_u = np.max(np.abs(harmonic_run.value("car.uM") - ref.value("uM")))
    assert err_q < 1e-4, err_q
    assert err_u < 1e-4, err_u
    np.testing.assert_allclose(harmonic_run.value("building.v0"),
                               0.3 * np.sin(2 * np.pi * 0.25 * harmonic_run.times),
                               rtol=0, atol=1e-14)


def test_error_control_rolls_back_through_fmu_states(harmonic_ssp):
    """Step doubling keeps the two half steps and restores the FMUs after the trial step:
    with a tolerance it always meets, its result is the fixed run at half the step, bit
    for bit -- so every restore through the FMUs' states was exact."""
    t_end = 8.0
    with load_system(harmonic_ssp) as system:
        ec = run_cosim(system, MasterConfig(step=2 * H, t_end=t_end, error_control=1e9,
                                            record=("car.q1", "car.uM_dot")))
        fixed = run_cosim(system, MasterConfig(step=H, t_end=t_end, record_every=2,
                                               record=("car.q1", "car.uM_dot")))
    assert ec.success, ec.message
    assert ec.n_steps == round(t_end / (2 * H)) and ec.n_fmu_steps == 3 * 2 * ec.n_steps
    np.testing.assert_array_equal(ec.values(), fixed.values())


def test_error_control_rejects_and_meets_the_fixed_step_accuracy(harmonic_ssp):
    """0-20 s with a local tolerance: steps are rejected and halved where needed; the
    result is as accurate as the fixed 0.01 s run (same kept step), with fewer accepted
    steps. (Step doubling costs three FMU steps per accepted step; for this system, whose
    coupling error is spread evenly over the run, it saves communication points, not
    FMU work -- see the report.)"""
    t_end, out = 20.0, 0.04
    params = Parameters().replace(car_mass=550.0)
    ref = solve_deterministic(params, t_end=t_end, dt_output=out, rtol=1e-12, atol=1e-14)
    with load_system(harmonic_ssp) as system:
        ec = run_cosim(system, MasterConfig(step=out, t_end=t_end, error_control=1e-8,
                                            record=("car.q1",)))
        fixed = run_cosim(system, MasterConfig(step=H, t_end=t_end, record=("car.q1",),
                                               record_every=round(out / H)))
    assert ec.success, ec.message
    assert ec.n_rejected > 0
    err_ec = np.max(np.abs(ec.value("car.q1") - ref.value("q1")))
    err_fixed = np.max(np.abs(fixed.value("car.q1") - ref.value("q1")))
    assert err_ec <= 1.05 * err_fixed, (err_ec, err_fixed)
    assert ec.n_steps < fixed.n_steps


def test_error_control_learns_how_the_error_grows_with_the_step(harmonic_ssp):
    """The coupling error of this system grows faster with the step than the assumed
    H^2 (order 1): the controller measures err(2H) / err(H) at its first rejection and
    then stops retrying the too-large step (with the assumed growth alone it did so at a
    third of the steps: 264 rejections for 764 accepted steps, tol 1e-7)."""
    with load_system(harmonic_ssp) as system:
        ec = run_cosim(system, MasterConfig(step=0.04, t_end=20.0, error_control=1e-7,
                                            record=("car.q1",)))
    assert ec.success, ec.message
    sizes = np.unique(np.round(ec.accepted_steps[:, 1], 9))
    assert len(sizes) >= 2, sizes  # the step does change over the run
    assert 0 < ec.n_rejected <= 0.05 * ec.n_steps, (ec.n_rejected, ec.n_steps)


def test_global_error_control_beats_the_fixed_step(harmonic_ssp, harmonic_run):
    """Global error control (h, 2h, 4h chains, Richardson extrapolation) at tol 1e-4 m:
    within tolerance of the in-process solver, its estimate within 10 % of that error,
    and more accurate than the fixed 0.01 s run, which takes more than twice its FMU steps
    -- so the fixed step of the same accuracy needs even more. (The local controller does
    not beat the fixed step on this system; see the report.)"""
    params = Parameters().replace(car_mass=550.0)
    with load_system(harmonic_ssp) as system:
        res = run_cosim(system, MasterConfig(step=0.08, t_end=T_END, record=("car.q1",),
                                             error_control=1e-4, error_estimate="global",
                                             error_order=2))
    assert res.success, res.message
    ref = solve_deterministic(params, times=res.times, rtol=1e-11, atol=1e-13).value("q1")
    err = np.max(np.abs(res.value("car.q1") - ref))
    assert err <= 1e-4, err
    # the estimates sit at every other output point (4h = 0.16 s): compared there
    rows = np.searchsorted(res.times, res.error_estimates["time"] - 1e-9)
    np.testing.assert_allclose(res.times[rows], res.error_estimates["time"], atol=1e-12)
    at = np.abs(res.value("car.q1")[rows] - ref[rows])
    assert float(np.max(res.error_estimates["car.q1"])) == pytest.approx(np.max(at), rel=0.1)
    assert 0.9 < res.attempts[-1]["order_ratio"] / 4 < 1.1  # global order 2 measured
    fixed = harmonic_run.value("car.q1")[::8]  # step 0.01 s on the same 0.08 s grid
    np.testing.assert_allclose(harmonic_run.times[::8], res.times, rtol=0, atol=1e-12)
    assert np.max(np.abs(fixed - ref)) > err
    assert harmonic_run.n_fmu_steps > 2 * res.n_fmu_steps, (harmonic_run.n_fmu_steps,
                                                            res.n_fmu_steps)


def test_global_error_control_refuses_noise_drawn_per_step(real_fmus, tmp_path):
    """Narrow-band sway draws its noise per communication step, so the h, 2h and 4h
    trajectories see different noise and do not converge: after three attempts whose
    measured orders are all wrong the run stops saying so, instead of returning an
    extrapolation of noise."""
    ssp = write_standard_system(tmp_path / "nb.ssp", fmus=real_fmus, mode="narrowband", seed=3)
    res = run_cosim(ssp, MasterConfig(step=0.08, t_end=8.0, record=("car.q1",),
                                      error_control=1e-4, error_estimate="global",
                                      error_order=2))
    assert not res.success
    assert "the error does not behave as h^2" in res.message
    assert "do not converge as the communication step shrinks" in res.message
    assert len(res.attempts) == 3


# --- command line -----------------------------------------------------------------------------

def _run(argv):
    parser = cosim_parser()
    args = parser.parse_args([str(a) for a in argv])
    return args.func(args)


@pytest.mark.slow
def test_cli_system_cosim_and_ensemble(tmp_path, capsys):
    ssp = tmp_path / "nb.ssp"
    assert _run(["system", "--mode", "narrowband", "--seed", "3", "--set", "car_mass=600",
                 "--t-end", "2", "--out", ssp]) == 0
    assert "wrote" in capsys.readouterr().out
    out = tmp_path / "run.csv"
    assert _run(["cosim", ssp, "--step", "0.02", "--output", out, "--record", "car.q1",
                 "--record", "building.v0", "--no-progress"]) == 0
    cols = read_csv(out)
    assert list(cols) == ["time", "car.q1", "building.v0"] and len(cols["time"]) == 101
    assert np.std(cols["building.v0"]) > 0
    # the same system, another seed through --set
    assert _run(["cosim", ssp, "--step", "0.02", "--output", tmp_path / "b.csv", "--set",
                 "building.seed=4", "--record", "building.v0", "--no-progress"]) == 0
    assert not np.array_equal(read_csv(tmp_path / "b.csv")["building.v0"], cols["building.v0"])
    stats = tmp_path / "stats.csv"
    assert _run(["cosim-ensemble", ssp, "--samples", "3", "--threads", "1", "--step", "0.05",
                 "--output", stats, "--no-progress", "--progress", "off"]) == 0
    s = read_csv(stats)
    assert {"time", "mean_q1", "var_uM", "se_mean_X"} <= set(s)
    assert len(s["time"]) == 41


def test_cli_global_error_control(harmonic_ssp, tmp_path, capsys):
    out = tmp_path / "g.csv"
    assert _run(["cosim", harmonic_ssp, "--step", "0.08", "--t-end", "8", "--error-control",
                 "1e-4", "--error-estimate", "global", "--error-order", "2", "--record",
                 "car.q1", "--output", out, "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "global error control 0.0001: h = 0.04 s after 1 attempt(s)" in printed
    assert len(read_csv(out)["time"]) == 101


def test_cli_errors(tmp_path, real_fmus):
    with pytest.raises(SystemFileError, match="does not exist"):
        _run(["cosim", tmp_path / "none.ssp", "--output", tmp_path / "x.csv"])
    ssp = write_standard_system(tmp_path / "h.ssp", fmus=real_fmus, t_end=None, step=None)
    with pytest.raises(ParameterError, match="--step is required"):
        _run(["cosim", ssp, "--output", tmp_path / "x.csv"])
    with pytest.raises(ParameterError, match=r"car.car_mass = 'heavy' is invalid"):
        _run(["cosim", ssp, "--step", "0.1", "--t-end", "1", "--set", "car.car_mass=heavy",
              "--output", tmp_path / "x.csv"])
    # a failed run: the car's parameters are rejected at initialization (fmi2Error)
    with pytest.raises(IntegrationError, match=r"component 'car' returned fmi2Error in "
                                               r"fmi2ExitInitializationMode"):
        _run(["cosim", ssp, "--step", "0.1", "--t-end", "1", "--set", "car.car_mass=-5",
              "--output", tmp_path / "x.csv", "--no-progress"])


def test_failing_fmu_inside_the_standard_system(harmonic_ssp):
    """A sway far beyond any physical one makes the CableCar state overflow: the FMU returns
    fmi2Error from fmi2DoStep; the master stops, names component, function, time and the
    FMU's reason, records nothing past the last good point, and runs again after a reset."""
    cfg = MasterConfig(step=0.1, t_end=2.0, record=("car.q1",), output_limit=1e300)
    with load_system(harmonic_ssp) as system, Master(system, cfg) as master:
        with np.errstate(all="ignore"):  # the FMU runs in this interpreter
            bad = master.run({"building.sway_amplitude": 1e100})
        good = master.run()
    assert not bad.success
    assert bad.message.startswith("component 'car' returned fmi2Error in fmi2DoStep at t = 0 s")
    assert "the state became non-finite" in bad.message
    assert len(bad.times) == 1 and bad.t_reached == 0.0
    assert good.success and len(good.times) == 21


@pytest.mark.slow
def test_gauss_seidel_is_second_order_and_as_accurate_as_jacobi(harmonic_ssp, harmonic_run):
    """Gauss-Seidel steps the building first, so the car gets v0, v0', v0'', v0''' at the
    end of its step; the master re-expands that Taylor data about the start of the car's
    step (CableCar declares the four inputs as a derivative chain). Measured against the
    in-process solver on q1, 0-60 s through the resonance: the error at 0.01 s is no larger
    than Jacobi's, and halving the step divides it by 4 (order 2, within 0.15)."""
    params = Parameters().replace(car_mass=550.0)
    times = np.arange(round(T_END / 0.02) + 1) * 0.02
    ref = solve_deterministic(params, times=times, rtol=1e-11, atol=1e-13)
    assert ref.success, ref.message
    errors = {}
    with load_system(harmonic_ssp) as system:
        for h in (0.02, 0.01):
            every = round(0.02 / h)
            res = run_cosim(system, MasterConfig(step=h, t_end=T_END, record=("car.q1",),
                                                 record_every=every, algorithm="gauss-seidel"))
            assert res.success, res.message
            errors[h] = float(np.max(np.abs(res.value("car.q1") - ref.value("q1"))))
    jacobi = float(np.max(np.abs(harmonic_run.value("car.q1")[::2] - ref.value("q1"))))
    assert errors[0.01] <= jacobi, (errors, jacobi)
    order = np.log2(errors[0.02] / errors[0.01])
    assert abs(order - 2.0) < 0.15, (errors, order)
