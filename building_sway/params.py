"""Model parameters: frozen dataclasses with unit, paper symbol and valid range per field.

The defaults are the paper's (Section 5) with the decisions of ``MODEL.md`` §3-4.
Every field name is unique across the groups, so a flat ``name=value`` override
(CLI ``--set``, sweeps, FMU parameters) is unambiguous; the paper symbol of each
field is accepted as an alias (``V=3.0`` is ``travel_speed=3.0``).

SI units inside: lengths in m, masses in kg, forces in N, times in s, angles in
rad. The one exception is the sway frequency, given in Hz as the paper gives it
(``sway_frequency_hz``, f0); ``SwayParams.omega0`` is the angular frequency
Omega0 = 2 pi f0 in rad/s used by the equations.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from .errors import ParameterError
from .validation import choice, integer, interval, range_error, real

__all__ = [
    "BuildingParams",
    "RopeCarParams",
    "ProfileParams",
    "SwayParams",
    "Parameters",
    "SWAY_SHAPES",
    "PROFILE_KINDS",
    "field_info",
    "SWAY_MODES",
    "SEED_MAX",
    "check_sway_source",
    "load_parameters",
    "parse_overrides",
]

SWAY_SHAPES = ("cubic", "paper", "cantilever")
PROFILE_KINDS = ("trapezoidal", "constant_speed")
#: Modes of the sway generator (the BuildingSway FMU): A0 sin(Omega0 t + phi), or the
#: narrow-band filter of Eq. (3.1) driven by seeded white noise.
SWAY_MODES = ("harmonic", "narrowband")
#: Largest noise seed of the sway generator (an FMI Integer is 32-bit).
SEED_MAX = 2 ** 31 - 1


def check_sway_source(mode, seed) -> tuple[str, int]:
    """``(mode, seed)`` of the sway generator, checked (:data:`SWAY_MODES`, [0, SEED_MAX])."""
    return choice("mode", mode, SWAY_MODES), integer("seed", seed, lo=0, hi=SEED_MAX)


def _p(default, unit: str, symbol: str, doc: str, *, lo=None, hi=None,
       lo_closed: bool = False, hi_closed: bool = False, integer: bool = False,
       choices: tuple[str, ...] | None = None):
    """A dataclass field carrying unit, symbol, description and valid range."""
    return field(default=default, metadata=dict(
        unit=unit, symbol=symbol, doc=doc, lo=lo, hi=hi, lo_closed=lo_closed,
        hi_closed=hi_closed, integer=integer, choices=choices))


def _range_text(meta: Mapping[str, Any]) -> str:
    if meta["choices"] is not None:
        return "one of " + ", ".join(repr(c) for c in meta["choices"])
    kind = "an integer in " if meta["integer"] else ""
    return kind + interval(meta["lo"], meta["hi"], meta["lo_closed"], meta["hi_closed"])


def _validate_fields(obj) -> None:
    """Check every field of a parameter dataclass against its metadata (validation's rule:
    no bools or strings for numbers, numpy scalars accepted); reals are stored as float."""
    for f in dataclasses.fields(obj):
        meta, value = f.metadata, getattr(obj, f.name)
        if meta["choices"] is not None:
            choice(f.name, value, meta["choices"], meta["unit"])
        elif meta["integer"]:
            object.__setattr__(obj, f.name, integer(f.name, value, lo=meta["lo"],
                                                    hi=meta["hi"], unit=meta["unit"]))
        else:
            object.__setattr__(obj, f.name, real(
                f.name, value, meta["unit"], lo=meta["lo"], hi=meta["hi"],
                lo_closed=meta["lo_closed"], hi_closed=meta["hi_closed"]))


class _Group:
    """Base of the parameter groups: every field checked against its metadata."""

    def __post_init__(self):
        _validate_fields(self)


@dataclass(frozen=True)
class BuildingParams(_Group):
    """The host building (Eqs. 2.5-2.6)."""

    building_height: float = _p(243.5, "m", "Z0", "height of the building, Eq. (2.6)", lo=0.0)
    sway_shape: str = _p("cubic", "-", "Psi",
                         "sway shape Psi(eta): 'cubic' 3eta^2-2eta^3 (MODEL.md fix), "
                         "'paper' 3eta^2+2eta^3 (as printed), 'cantilever' (3eta^2-eta^3)/2",
                         choices=SWAY_SHAPES)

@dataclass(frozen=True)
class RopeCarParams(_Group):
    """The rope and the car (Eqs. 2.8-2.9)."""

    rope_mass_per_length: float = _p(1.3, "kg/m", "m", "rope mass per unit length", lo=0.0)
    rope_axial_stiffness: float = _p(15.1e6, "N", "EA", "rope axial stiffness E*A", lo=0.0)
    car_mass: float = _p(500.0, "kg", "M", "mass of the car", lo=0.0)
    rope_damping_ratio: float = _p(0.03, "-", "zeta_r", "modal damping ratio of the rope modes",
                                   lo=0.0, hi=1.0, lo_closed=True)
    car_damping_ratio: float = _p(0.03, "-", "zeta_M", "damping ratio of the car's vertical mode",
                                  lo=0.0, hi=1.0, lo_closed=True)
    n_modes: int = _p(1, "-", "N", "number of rope sine modes in Eq. (2.7)", lo=1, hi=64,
                      lo_closed=True, hi_closed=True, integer=True)
    gravity: float = _p(9.81, "m/s2", "g", "acceleration of gravity", lo=0.0)

@dataclass(frozen=True)
class ProfileParams(_Group):
    """The travel profile of the car (MODEL.md §3): L(t) from L0 to L_end."""

    initial_length: float = _p(7.5, "m", "L0", "rope length at t = 0", lo=0.0)
    final_length: float = _p(207.5, "m", "L_end", "rope length when the car stops", lo=0.0)
    travel_speed: float = _p(3.5, "m/s", "V", "cruise speed of the car (magnitude)", lo=0.0)
    acceleration: float = _p(1.0, "m/s2", "a_acc",
                             "magnitude of the acceleration from rest to V", lo=0.0)
    deceleration: float = _p(1.0, "m/s2", "a_dec",
                             "magnitude of the deceleration from V to rest", lo=0.0)
    profile_kind: str = _p("trapezoidal", "-", "profile",
                           "'trapezoidal' (accelerate, cruise, decelerate, stop) or "
                           "'constant_speed' (V from t = 0, stop at L_end)",
                           choices=PROFILE_KINDS)

    def __post_init__(self):
        super().__post_init__()
        if self.final_length == self.initial_length:
            raise range_error("final_length", self.final_length, "m",
                              f"any length in (0, Z0) other than initial_length = "
                              f"{self.initial_length:g} m", "no travel")
        if self.profile_kind == "trapezoidal":
            travel = abs(self.final_length - self.initial_length)
            need = self.travel_speed ** 2 * (0.5 / self.acceleration + 0.5 / self.deceleration)
            if need > travel:
                raise range_error(
                    "travel_speed", self.travel_speed, "m/s",
                    f"(0, {math.sqrt(travel / (0.5 / self.acceleration + 0.5 / self.deceleration)):.6g}]",
                    f"the profile needs {need:.6g} m to reach its speed and stop, "
                    f"but the travel |final_length - initial_length| is {travel:.6g} m")


@dataclass(frozen=True)
class SwayParams(_Group):
    """Building sway at the top of the rope: harmonic (Sec. 2) or narrow-band (Eqs. 3.1-3.3)."""

    sway_amplitude: float = _p(0.3, "m", "A0", "amplitude of the sway at the top of the rope",
                               lo=0.0)
    sway_frequency_hz: float = _p(0.25, "Hz", "f0", "sway frequency f0 = Omega0 / (2 pi)", lo=0.0)
    sway_phase: float = _p(0.0, "rad", "phi", "phase of the harmonic sway A0 sin(Omega0 t + phi)")
    filter_damping_ratio: float = _p(0.01, "-", "zeta_f",
                                     "damping ratio of the second-order sway filter, Eq. (3.1)",
                                     lo=0.0, hi=1.0)
    spectral_level: float = _p(0.01, "m2/s3", "S0",
                               "white-noise spectral level driving the first-order filter, "
                               "Eq. (3.1)", lo=0.0)

    @property
    def omega0(self) -> float:
        """Angular sway frequency Omega0 = 2 pi f0 [rad/s]."""
        return 2.0 * math.pi * self.sway_frequency_hz


_GROUPS = {"building": BuildingParams, "rope": RopeCarParams,
           "profile": ProfileParams, "sway": SwayParams}


@dataclass(frozen=True)
class Parameters:
    """All model parameters; the paper's case by default (MODEL.md §4)."""

    building: BuildingParams = field(default_factory=BuildingParams)
    rope: RopeCarParams = field(default_factory=RopeCarParams)
    profile: ProfileParams = field(default_factory=ProfileParams)
    sway: SwayParams = field(default_factory=SwayParams)

    def __post_init__(self):
        z0 = self.building.building_height
        for name in ("initial_length", "final_length"):
            value = getattr(self.profile, name)
            if not value < z0:
                raise range_error(name, value, "m", f"(0, {z0:g}) (0 < L < Z0 = building_height)")
        rope, prof = self.rope, self.profile
        g = rope.gravity
        a_down = prof.acceleration if prof.final_length > prof.initial_length else prof.deceleration
        if prof.profile_kind == "trapezoidal" and not a_down < g:
            which = "acceleration" if prof.final_length > prof.initial_length else "deceleration"
            raise range_error(which, getattr(prof, which), "m/s2", f"(0, {g:g}) (below gravity)",
                              "the car would fall faster than gravity and the rope go slack")
        # Positive modal stiffness K_1 of Eq. (4.18) over the whole run: with
        # T = (M + m L)(g - a), cbar^2 - V^2 + (L/2)(a - g) = (M/m + L/2)(g - a) - V^2.
        a_max = a_down if prof.profile_kind == "trapezoidal" else 0.0
        l_min = min(prof.initial_length, prof.final_length)
        v_max = math.sqrt((rope.car_mass / rope.rope_mass_per_length + l_min / 2) * (g - a_max))
        if not prof.travel_speed < v_max:
            raise range_error("travel_speed", prof.travel_speed, "m/s", f"(0, {v_max:.6g})",
                              "the rope's lateral stiffness K_r of Eq. (4.18) would not be positive")

    # --- flat access -------------------------------------------------------
    def flat(self) -> dict[str, Any]:
        """All fields as one ``{name: value}`` dict."""
        out: dict[str, Any] = {}
        for group in _GROUPS:
            out.update(dataclasses.asdict(getattr(self, group)))
        return out

    def replace(self, **changes: Any) -> "Parameters":
        """A copy with fields changed by flat name or paper symbol (validated)."""
        per_group: dict[str, dict[str, Any]] = {g: {} for g in _GROUPS}
        for key, value in changes.items():
            group, name = resolve_name(key)
            per_group[group][name] = value
        kwargs = {g: dataclasses.replace(getattr(self, g), **per_group[g]) if per_group[g]
                  else getattr(self, g) for g in _GROUPS}
        return Parameters(**kwargs)

    def to_toml(self) -> str:
        """The parameters as TOML text (one table per group, units in comments)."""
        lines = []
        for group in _GROUPS:
            obj = getattr(self, group)
            lines.append(f"[{group}]")
            for f in dataclasses.fields(obj):
                value = getattr(obj, f.name)
                text = f'"{value}"' if isinstance(value, str) else repr(value)
                lines.append(f"{f.name} = {text}  # [{f.metadata['unit']}] {f.metadata['symbol']}: "
                             f"{f.metadata['doc']}")
            lines.append("")
        return "\n".join(lines)

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any]) -> "Parameters":
        """Parameters from a nested (``{group: {name: value}}``) or flat mapping."""
        flat: dict[str, Any] = {}
        for key, value in data.items():
            if key in _GROUPS and isinstance(value, Mapping):
                for name, v in value.items():
                    group, resolved = resolve_name(name)
                    if group != key:
                        raise ParameterError(
                            f"parameter {name!r} belongs to table [{group}], not [{key}]")
                    flat[resolved] = v
            else:
                flat[resolve_name(key)[1]] = value
        return cls().replace(**flat)


def field_info() -> dict[str, dict[str, Any]]:
    """Metadata for every field: ``{name: {group, unit, symbol, doc, default, range}}``."""
    info = {}
    for group, cls in _GROUPS.items():
        for f in dataclasses.fields(cls):
            info[f.name] = dict(group=group, unit=f.metadata["unit"], symbol=f.metadata["symbol"],
                                doc=f.metadata["doc"], default=f.default,
                                range=_range_text(f.metadata), type=f.type,
                                choices=f.metadata["choices"], integer=f.metadata["integer"])
    return info


def resolve_name(key: str) -> tuple[str, str]:
    """``(group, field name)`` for a field name or paper symbol; ``ParameterError`` if unknown."""
    info = field_info()
    if key in info:
        return info[key]["group"], key
    for name, meta in info.items():
        if meta["symbol"] == key:
            return meta["group"], name
    raise ParameterError(f"unknown parameter {key!r}; known names: {', '.join(info)}")


def parse_value(key: str, text: str) -> Any:
    """Convert the text of a ``name=value`` override to the field's type."""
    _, name = resolve_name(key)
    meta = field_info()[name]
    if meta["choices"] is not None:
        return text
    try:
        return int(text) if meta["integer"] else float(text)
    except ValueError:
        kind = "an integer" if meta["integer"] else "a number"
        raise ParameterError(f"{name} = {text!r} is not {kind} (unit {meta['unit']}; "
                             f"valid range {meta['range']})") from None


def parse_overrides(items) -> dict[str, Any]:
    """``{name: value}`` from ``NAME=VALUE`` texts (CLI ``--set``), values converted to the
    fields' types; ``ParameterError`` for a malformed item or an unknown name."""
    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise ParameterError(f"--set expects NAME=VALUE, got {item!r}")
        name, text = item.split("=", 1)
        out[name.strip()] = parse_value(name.strip(), text.strip())
    return out


def load_parameters(path: str | Path | None = None, overrides: Mapping[str, Any] | None = None
                    ) -> Parameters:
    """Parameters from an optional TOML file, then flat overrides (names or symbols)."""
    params = Parameters()
    if path is not None:
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except FileNotFoundError:
            raise ParameterError(f"config file {str(path)!r} does not exist") from None
        except tomllib.TOMLDecodeError as exc:
            raise ParameterError(f"config file {str(path)!r} is not valid TOML: {exc}") from None
        params = Parameters.from_mapping(data)
    if overrides:
        params = params.replace(**dict(overrides))
    return params
