"""The master on the edge cases of third-party FMUs: outputs without start values in a
loop, array outputs that diverge, mapped integers that do not fit, structural parameters,
an FMU ending the run under error control, and Taylor chains behind an array input.

References: the Reference FMUs' own values (Feedthrough passes its inputs through,
StateSpace's y = C x + D u with x' = A x + B u, Stair's counter), a fixed-step run of the
same system (verified against the FMUs' reference results in test_reference_fmus), and the
Taylor re-expansion written out by hand.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from building_sway.cosim.builder import SystemBuilder
from building_sway.cosim.coupling import _FloatInputs
from building_sway.cosim.master import MasterConfig, run_cosim
from building_sway.cosim.ssp import IntegerMappingTransformation
from building_sway.cosim.system import load_system
from building_sway.errors import ParameterError, SystemFileError

from reference_fmus import fmu

pytestmark = pytest.mark.fmu


def test_a_string_loop_starts_from_outputs_without_start_values(tmp_path):
    """Feedthrough's String_output has no start value: the loop a -> b -> a starts from
    the values the FMUs compute in initialization (their inputs' start 'Set me!')."""
    b = SystemBuilder("strings")
    b.add("a", fmu(3, "Feedthrough"))
    b.add("b", fmu(3, "Feedthrough"))
    b.connect("a.String_output", "b.String_input")
    b.connect("b.String_output", "a.String_input")
    with load_system(b.write(tmp_path / "s.ssp")) as system:
        res = run_cosim(system, MasterConfig(step=0.1, t_end=0.3,
                                             record=("a.String_output", "b.String_output")))
    assert res.success, res.message
    assert list(res.value("b.String_output")) == ["Set me!"] * 4
    assert list(res.value("a.String_output")) == ["Set me!"] * 4


def test_a_diverging_array_output_is_named_by_its_element(tmp_path):
    """StateSpace with A = B = C = D = I, x0 = 0, u = (1, 2, 3): y_k = u_k e^t. At t = 3.5 s
    every y_k < 100 (3 e^3.5 = 99.3); at 4 s y[1] and y[2] exceed it, and the message names
    the first of them, an element past the first of the array."""
    b = SystemBuilder("ss")
    b.add("ss", fmu(3, "StateSpace"))
    with load_system(b.write(tmp_path / "ss.ssp")) as system:
        res = run_cosim(system, MasterConfig(step=0.5, t_end=10.0, record=("ss.y",),
                                             output_limit=100.0))
    assert not res.success
    assert "diverged at t = 4 s: ss.y[1] = " in res.message, res.message
    assert "exceeds output_limit = 100" in res.message
    np.testing.assert_allclose(res.value("ss.y[2]")[:3], 3.0 * np.exp([0.0, 0.5, 1.0]),
                               rtol=0.02)  # the FMU's own fixed-step integration


def test_a_mapped_integer_that_does_not_fit_the_input_stops_the_run(tmp_path):
    """Int64 -> Int8 through an ssc:IntegerMappingTransformation: 1000 is passed unchanged
    (unmapped) and does not fit Int8; the run stops naming the connection and the range
    instead of passing 1000 mod 256."""
    b = SystemBuilder("narrow")
    b.add("a", fmu(3, "Feedthrough"), parameters={"Int64_input": 1000})
    b.add("b", fmu(3, "Feedthrough"))
    b.connect("a.Int64_output", "b.Int8_input",
              transformation=IntegerMappingTransformation(((1, 2),)))
    with load_system(b.write(tmp_path / "n.ssp")) as system:
        res = run_cosim(system, MasterConfig(step=0.1, t_end=0.3, record=("b.Int8_output",)))
        assert not res.success
        assert "a.Int64_output" in res.message and "b.Int8_input" in res.message
        assert "= 1000 is invalid" in res.message and "[-128, 127]" in res.message
        # a value the map sends into range passes
        ok = run_cosim(system, MasterConfig(step=0.1, t_end=0.3, record=("b.Int8_output",)),
                       parameters={"a.Int64_input": 1})
    assert ok.success and list(ok.value("b.Int8_output"))[-1] == 2


def test_structural_parameters_are_refused_with_the_reason(tmp_path):
    """StateSpace's m, n, r size its arrays; they can be set only in FMI 3.0 configuration
    mode, which the master does not use."""
    b = SystemBuilder("ss")
    with pytest.raises(SystemFileError, match="structural parameter"):
        b.add("ss", fmu(3, "StateSpace"), parameters={"n": 2})
    b.add("ss", fmu(3, "StateSpace"))
    with load_system(b.write(tmp_path / "ss.ssp")) as system:
        with pytest.raises(ParameterError, match="ss.n.*structural parameter.*configuration"):
            run_cosim(system, MasterConfig(step=1.0, t_end=1.0), parameters={"ss.n": 2})
        res = run_cosim(system, MasterConfig(step=1.0, t_end=1.0),
                        parameters={"ss.x0": (1.0, 1.0, 1.0)})
    assert res.success


def test_ssp_integer_parameter_values_are_32_bits():
    b = SystemBuilder("wide")
    with pytest.raises(ParameterError, match=r"Int64_input = 1099511627776 .*32 bits"):
        b.add("a", fmu(3, "Feedthrough"), parameters={"Int64_input": 2 ** 40})


def _stair_system(tmp_path):
    b = SystemBuilder("stair")
    b.add("stair", fmu(2, "Stair"))
    b.add("d", fmu(2, "Dahlquist"))
    return b.write(tmp_path / "stair.ssp")


@pytest.mark.parametrize("estimate", ["local", "global"])
def test_an_fmu_ending_the_run_under_error_control(tmp_path, estimate):
    """Stair ends the simulation at t = 9 s. Under local control the run ends there (the
    trial step over it is undone, not taken for the end); under global control the
    extrapolated results end at the last whole period before it, and the integer counter
    recorded beside them is the fine chain's: equal, point by point, to a fixed-step run's."""
    cfg = dict(step=0.5, t_end=12.0, record=("stair.counter", "d.x"))
    with load_system(_stair_system(tmp_path)) as system:
        fixed = run_cosim(system, MasterConfig(**cfg))
        res = run_cosim(system, MasterConfig(**cfg, error_control=1e-3,
                                             error_estimate=estimate))
    assert fixed.success and fixed.t_reached == pytest.approx(9.0), fixed.message
    assert res.success, res.message
    assert "'stair' asked to end the simulation at t = 9 s" in res.message
    counter, times = res.value("stair.counter"), res.times
    if estimate == "local":
        assert res.t_reached == pytest.approx(9.0) and times[-1] == pytest.approx(9.0)
    else:
        assert "the extrapolated results reach t = " in res.message
        assert 8.0 <= res.t_reached < 9.0 and times[-1] == pytest.approx(res.t_reached)
        assert res.n_steps > 0 and f"after {res.n_steps} steps" in res.message
    ref = dict(zip(np.round(fixed.times, 9), fixed.value("stair.counter")))
    assert times.size > 10
    for t, c in zip(times, counter):
        if round(t, 9) in ref:
            assert c == ref[round(t, 9)], t
    # the counter really counts: 1 at the start, one more every second
    assert counter[0] == 1 and counter[-1] == ref[round(times[-1], 9)] > 8


def _coupling(source_name, dest_name, vr, size=1, derivative_of=None):
    shape = (size,) if size > 1 else ()
    return SimpleNamespace(
        source="p", source_var=SimpleNamespace(name=source_name),
        dest_var=SimpleNamespace(name=dest_name, size=size, shape=shape,
                                 derivative_of=derivative_of, vr=vr),
        factor=1.0, offset=0.0)


def test_taylor_chains_behind_an_array_input_are_re_expanded_in_place():
    """Inputs w[3] (an array), u, u' = du/dt: under Gauss-Seidel u and u' (given at t + h)
    become u(t) = u(t + h) - h u'(t + h), u'(t): elements 3 and 4 of the buffer, not 1 and
    2 (the couplings' positions), and w untouched."""
    couplings = [_coupling("w", "w", 0, size=3), _coupling("u", "u", 1),
                 _coupling("du", "du", 2, derivative_of="u")]
    y_index = {("p", "w"): 0, ("p", "u"): 3, ("p", "du"): 4}
    Y = np.array([10.0, 20.0, 30.0, 2.0, 0.5])
    U = np.zeros(5)
    slave = SimpleNamespace(float_writer=lambda vrs, n, buf: (None, ()))
    spec = _FloatInputs(slave, couplings, y_index, Y, U, 0)
    assert spec.chains == [[3, 4]]
    spec.use_shift()
    spec.gather(Y, h=0.2)
    np.testing.assert_array_equal(U, [10.0, 20.0, 30.0, 2.0 - 0.2 * 0.5, 0.5])


def test_a_non_finite_float_parameter_is_refused(tmp_path):
    b = SystemBuilder("nan")
    b.add("a", fmu(3, "Feedthrough"))
    with load_system(b.write(tmp_path / "nan.ssp")) as system:
        for bad in (float("nan"), float("inf")):
            with pytest.raises(ParameterError, match=r"a.Float64_tunable_parameter = .* is "
                               r"invalid \(not finite\); valid range: a finite Float64"):
                run_cosim(system, MasterConfig(step=0.1, t_end=0.2),
                          parameters={"a.Float64_tunable_parameter": bad})
