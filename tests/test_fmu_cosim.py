"""Co-simulation with the FMUs: convergence to the in-process solution, narrow-band
statistics, and libcosimpy (OSP) against the fmpy master loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from building_sway import sway
from building_sway.deterministic import solve_deterministic
from building_sway.params import Parameters
from test_fmu_helpers import SWAY_OUTPUTS, Instance, couple, fmus  # noqa: F401

pytestmark = pytest.mark.fmu

T_END = 60.0  # the paper's run: the rope passes resonance (omega_1 = Omega0) at t = 37.6 s
STEPS = (0.04, 0.02, 0.01)


@pytest.fixture(scope="module")
def reference():
    """In-process deterministic solution on the 0.04 s grid (DOP853, tight tolerances)."""
    res = solve_deterministic(Parameters(), t_end=T_END, dt_output=0.04, rtol=1e-11,
                              atol=1e-13)
    assert res.success, res.message
    return res


@pytest.fixture(scope="module")
def errors(fmus, reference):
    """Max |q1 - q1_ref| on the common 0.04 s grid, per (jerk connected, step)."""
    out = {}
    for jerk in (False, True):
        for h in STEPS:
            car = Instance(fmus["CableCar"], "car")
            sw = Instance(fmus["BuildingSway"], "sway")
            car.initialize()
            sw.initialize()
            times, values = couple(car, sw, h=h, n_steps=round(T_END / h), jerk=jerk)
            car.free()
            sw.free()
            stride = round(0.04 / h)
            np.testing.assert_allclose(times[::stride], reference.times, rtol=0, atol=1e-9)
            out[jerk, h] = float(np.max(np.abs(values[::stride, 0] - reference.value("q1"))))
    return out


def _orders(errors, jerk):
    e = [errors[jerk, h] for h in STEPS]
    return [math.log2(e[i] / e[i + 1]) for i in range(len(e) - 1)]


@pytest.mark.slow
def test_held_acceleration_converges_at_first_order(errors):
    orders = _orders(errors, jerk=False)
    assert all(0.9 < p < 1.1 for p in orders), (orders, errors)
    assert errors[False, 0.01] > 1e-3  # the half-step delay of the forcing is visible


def test_jerk_input_converges_at_second_order(errors):
    orders = _orders(errors, jerk=True)
    assert all(1.85 < p < 2.15 for p in orders), (orders, errors)
    assert errors[True, 0.01] < 1e-4


def test_large_communication_steps_stay_stable_and_converged(fmus):
    """Whatever step the importer picks, the RK4 sub-steps keep the integration inside a
    step converged: halving max_substep changes the state by < 1e-5 of its range at h = 1 s."""
    runs = []
    for max_substep in (0.005, 0.0025):
        car = Instance(fmus["CableCar"], "car")
        sw = Instance(fmus["BuildingSway"], "sway")
        car.initialize(max_substep=max_substep)
        sw.initialize()
        runs.append(couple(car, sw, h=1.0, n_steps=20)[1])
        car.free()
        sw.free()
    assert np.all(np.isfinite(runs[0]))
    scale = np.max(np.abs(runs[1]), axis=0)
    assert np.all(np.max(np.abs(runs[0] - runs[1]), axis=0) < 1e-5 * scale)


# --- narrow-band sway statistics ---------------------------------------------------------------

N_SEEDS = 400
T_STAT = 10.0


@pytest.mark.parametrize("h, first_seed", [(0.1, 0), (0.5, 10_000)])
def test_narrowband_statistics_match_the_exact_filter(fmus, h, first_seed):
    """Sample mean and covariance of z = [v0, v0', X] at t = 10 s over 400 seeds agree with
    the exact moments (sway.mean_and_covariance) within 4 standard errors, at two
    communication steps: the FMU samples the exact transition, so the step does not
    matter."""
    inst = Instance(fmus["BuildingSway"], "stats")
    n_steps = round(T_STAT / h)
    z = np.empty((N_SEEDS, 3))
    vr = [inst.fmu.vr[n] for n in ("v0", "v0_dot", "X")]
    for i in range(N_SEEDS):
        if i:
            inst.slave.reset()
        inst.initialize(mode="narrowband", seed=first_seed + i)
        for k in range(n_steps):
            inst.slave.doStep(k * h, (k + 1) * h - k * h)
        z[i] = inst.slave.getReal(vr)
    inst.free()
    mean, cov = sway.mean_and_covariance(Parameters().sway, T_STAT)
    se_mean = np.sqrt(np.diag(cov) / N_SEEDS)
    assert np.all(np.abs(z.mean(axis=0) - mean) < 4 * se_mean), (z.mean(axis=0), mean, se_mean)
    d = np.diag(cov)
    se_cov = np.sqrt((np.outer(d, d) + cov ** 2) / N_SEEDS)  # Gaussian sample covariance
    sample = np.cov(z, rowvar=False)
    assert np.all(np.abs(sample - cov) < 4 * se_cov), (sample, cov, se_cov)


# --- libcosimpy (OSP) ------------------------------------------------------------------------------

def test_libcosimpy_matches_the_fmpy_master(fmus):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    h, n_steps = 0.01, 300
    names = ("q1", "q1_dot", "uM", "uM_dot", "v_mid", "tension_top")
    params = dict(car_mass=550.0)

    execution = CosimExecution.from_step_size(step_size=round(h * 1e9))
    car_slave = CosimLocalSlave(fmu_path=str(fmus["CableCar"].path), instance_name="car")
    sway_slave = CosimLocalSlave(fmu_path=str(fmus["BuildingSway"].path), instance_name="sway")
    car = execution.add_local_slave(car_slave)
    sw = execution.add_local_slave(sway_slave)
    car_vr = {v.name.decode(): v.reference for v in execution.slave_variables(car)}
    sway_vr = {v.name.decode(): v.reference for v in execution.slave_variables(sw)}
    for name in SWAY_OUTPUTS:
        assert execution.connect_real_variables(sw, sway_vr[name], car, car_vr[name]) == 0
    for name, value in params.items():
        assert execution.real_initial_value(car, car_vr[name], value)
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    cosim = np.empty((n_steps, len(names)))
    for k in range(n_steps):
        assert execution.step()
        cosim[k] = observer.last_real_values(car, [car_vr[n] for n in names])
    assert execution.status().current_time == round(n_steps * h * 1e9)

    car_i = Instance(fmus["CableCar"], "car")
    sw_i = Instance(fmus["BuildingSway"], "sway")
    car_i.initialize(**params)
    sw_i.initialize()
    _, direct = couple(car_i, sw_i, h=h, n_steps=n_steps, outputs=names)
    car_i.free()
    sw_i.free()
    assert np.max(np.abs(cosim[:, 0])) > 1e-3  # the rope does move
    np.testing.assert_allclose(cosim, direct[1:], rtol=1e-9, atol=1e-12)
