"""Parameter validation: every rule raises ValueError naming field, value, unit and range."""

import math

import pytest

from building_sway.errors import ParameterError
from building_sway.params import (
    BuildingParams, Parameters, ProfileParams, RopeCarParams, SwayParams, field_info,
    load_parameters,
)


def test_defaults_are_the_papers():
    p = Parameters()
    assert p.building.building_height == 243.5 and p.profile.initial_length == 7.5
    assert p.rope.car_mass == 500.0 and p.rope.rope_mass_per_length == 1.3
    assert p.rope.rope_axial_stiffness == 15.1e6 and p.rope.n_modes == 1
    assert p.rope.rope_damping_ratio == p.rope.car_damping_ratio == 0.03
    assert p.sway.sway_amplitude == 0.3 and p.sway.sway_frequency_hz == 0.25
    assert p.profile.travel_speed == 3.5 and p.profile.final_length == 207.5
    assert p.sway.spectral_level == 0.01 and p.sway.filter_damping_ratio == 0.01
    assert math.isclose(p.sway.omega0, 2 * math.pi * 0.25)


def test_every_field_has_unit_symbol_and_doc():
    for name, meta in field_info().items():
        assert meta["unit"] and meta["symbol"] and meta["doc"], name


BAD = [
    # (group class, field, value, text expected in the message)
    (RopeCarParams, "car_mass", 0.0, "kg"),
    (RopeCarParams, "car_mass", -5.0, "kg"),
    (RopeCarParams, "rope_mass_per_length", 0.0, "kg/m"),
    (RopeCarParams, "rope_axial_stiffness", -1.0, "N"),
    (RopeCarParams, "rope_damping_ratio", 1.0, "[0, 1)"),
    (RopeCarParams, "rope_damping_ratio", -0.01, "[0, 1)"),
    (RopeCarParams, "car_damping_ratio", 1.5, "[0, 1)"),
    (RopeCarParams, "n_modes", 0, "integer"),
    (RopeCarParams, "n_modes", 1.5, "not an integer"),
    (RopeCarParams, "car_mass", math.nan, "not finite"),
    (RopeCarParams, "rope_axial_stiffness", math.inf, "not finite"),
    (BuildingParams, "building_height", 0.0, "m"),
    (BuildingParams, "sway_shape", "round", "one of"),
    (ProfileParams, "initial_length", -1.0, "m"),
    (ProfileParams, "travel_speed", 0.0, "m/s"),
    (ProfileParams, "acceleration", math.nan, "not finite"),
    (ProfileParams, "deceleration", 0.0, "m/s2"),
    (SwayParams, "sway_amplitude", 0.0, "m"),
    (SwayParams, "sway_frequency_hz", -0.25, "Hz"),
    (SwayParams, "filter_damping_ratio", 1.0, "(0, 1)"),
    (SwayParams, "spectral_level", 0.0, "m2/s3"),
    (SwayParams, "sway_phase", math.inf, "not finite"),
]


@pytest.mark.parametrize("cls,name,value,text", BAD)
def test_invalid_field_raises_value_error_naming_it(cls, name, value, text):
    with pytest.raises(ValueError) as exc:
        cls(**{name: value})
    msg = str(exc.value)
    assert name in msg and text in msg and "valid range" in msg
    assert isinstance(exc.value, ParameterError)


@pytest.mark.parametrize("name,value", [("initial_length", 243.5), ("initial_length", 300.0),
                                        ("final_length", 250.0)])
def test_lengths_must_lie_inside_the_building(name, value):
    with pytest.raises(ValueError, match=f"{name} = {value}.*Z0"):
        Parameters().replace(**{name: value})


def test_profile_that_cannot_reach_its_speed_and_stop():
    with pytest.raises(ValueError, match="travel_speed.*needs .* m to reach its speed and stop"):
        ProfileParams(initial_length=7.5, final_length=12.0, travel_speed=3.5)
    # exactly enough travel is allowed (triangular profile)
    ProfileParams(initial_length=7.5, final_length=7.5 + 3.5 ** 2, travel_speed=3.5)
    # constant speed needs no run-up
    ProfileParams(initial_length=7.5, final_length=8.0, travel_speed=3.5,
                  profile_kind="constant_speed")


def test_no_travel_and_free_fall_are_rejected():
    with pytest.raises(ValueError, match="final_length.*no travel"):
        ProfileParams(initial_length=50.0, final_length=50.0)
    with pytest.raises(ValueError, match="acceleration.*below gravity"):
        Parameters().replace(acceleration=10.0)
    with pytest.raises(ValueError, match="travel_speed.*K_r"):
        Parameters().replace(travel_speed=65.0, profile_kind="constant_speed")


def test_replace_by_name_and_symbol_and_unknown_name():
    p = Parameters().replace(V=3.0, car_mass=600.0, N=2)
    assert p.profile.travel_speed == 3.0 and p.rope.car_mass == 600.0 and p.rope.n_modes == 2
    with pytest.raises(ValueError, match="unknown parameter 'speed'"):
        Parameters().replace(speed=3.0)


def test_toml_round_trip_and_errors(tmp_path):
    p = Parameters().replace(V=3.0, zeta_f=0.004, sway_shape="cantilever", n_modes=3)
    f = tmp_path / "p.toml"
    f.write_text(p.to_toml())
    assert load_parameters(f) == p
    assert load_parameters(f, {"M": 700}).rope.car_mass == 700.0
    flat = tmp_path / "flat.toml"
    flat.write_text("car_mass = 600\n[profile]\ntravel_speed = 2.0\n")
    q = load_parameters(flat)
    assert q.rope.car_mass == 600.0 and q.profile.travel_speed == 2.0
    wrong = tmp_path / "wrong.toml"
    wrong.write_text("[rope]\ntravel_speed = 2.0\n")
    with pytest.raises(ValueError, match="belongs to table \\[profile\\]"):
        load_parameters(wrong)
    broken = tmp_path / "broken.toml"
    broken.write_text("car_mass = = 3\n")
    with pytest.raises(ValueError, match="not valid TOML"):
        load_parameters(broken)
    with pytest.raises(ValueError, match="does not exist"):
        load_parameters(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[rope]\ncar_mass = -3.0\n")
    with pytest.raises(ValueError, match="car_mass = -3.0 kg is invalid"):
        load_parameters(bad)
