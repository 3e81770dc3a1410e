"""Units of SSP 1.0 and FMI (building_sway.cosim.units): the common names, a system's own
unit table first, and conversions refused between different dimensions."""

from __future__ import annotations

import math

import pytest

from building_sway.cosim.units import BaseUnit, base_unit, conversion, dimension_text
from building_sway.errors import SystemFileError


@pytest.mark.parametrize("src, dst, factor, offset", [
    ("mm", "m", 1e-3, 0.0), ("m", "mm", 1e3, 0.0), ("degC", "K", 1.0, 273.15),
    ("K", "degC", 1.0, -273.15), ("km/h", "m/s", 1 / 3.6, 0.0), ("m/s2", "m/s^2", 1.0, 0.0),
    ("deg", "rad", math.pi / 180, 0.0), ("bar", "Pa", 1e5, 0.0), ("kN", "N", 1e3, 0.0),
    ("h", "s", 3600.0, 0.0), ("min", "ms", 6e4, 0.0), ("g", "kg", 1e-3, 0.0),
    ("rpm", "rad/s", 2 * math.pi / 60, 0.0), ("1/s", "Hz", 1.0, 0.0), ("N.m", "J", 1.0, 0.0),
])
def test_common_unit_conversions(src, dst, factor, offset):
    a, b = conversion(src, dst)
    assert a == pytest.approx(factor, rel=1e-12) and b == pytest.approx(offset, abs=1e-12)


def test_unit_table_first_and_errors():
    table = {"mm": BaseUnit(m=1, factor=1e-2)}          # a file may define its own
    assert conversion("mm", "m", table) == pytest.approx((1e-2, 0.0))
    assert conversion(None, "m") == conversion("m", "") == conversion("x", "x") == (1.0, 0.0)
    assert base_unit("furlong") is None
    with pytest.raises(SystemFileError, match=r"connection a.y -> b.u: unit 'm' \(m\) cannot "
                                              r"be converted to 's' \(s\)"):
        conversion("m", "s", what="connection a.y -> b.u")
    with pytest.raises(SystemFileError, match=r"x: unit 'furlong' is not defined"):
        conversion("furlong", "m", what="x")
    with pytest.raises(SystemFileError, match=r"'Hz' \(s-1\) cannot be converted to 'rad/s'"):
        conversion("Hz", "rad/s")


def test_dimension_text():
    assert dimension_text(base_unit("N")) == "kg m s-2"
    assert dimension_text(base_unit("%")) == "1"
    assert base_unit("kg.m2/s2") == BaseUnit(kg=1, m=2, s=-2)
    assert base_unit("degC/s").offset == 0.0        # a rate: a difference of temperatures
