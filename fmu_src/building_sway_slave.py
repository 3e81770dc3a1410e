"""The BuildingSway FMU slave: the sway at the top of the rope, harmonic or narrow-band.

Outputs: v0 [m], v0_dot [m/s], v0_ddot [m/s2], v0_dddot [m/s3] and X [m/s2], the
excitation of the second-order sway filter of Eq. (3.1).

``mode = "harmonic"``
    v0 = A0 sin(Omega0 t + phi) with exact derivatives (``model.harmonic_sway``). X is what
    Eq. (3.1) assigns to this path, X = v0'' + 2 zeta_f Omega0 v0' + Omega0^2 v0, which for
    the harmonic path is exactly 2 zeta_f Omega0 v0' (evaluated in that form), so that
    (v0, v0', X) satisfy Eq. (3.1) in both modes.
``mode = "narrowband"``
    z = [v0, v0', X] follows the filter of Eq. (3.1) driven by white noise, sampled from its
    exact transition over each communication step, z(t + h) = Phi(h) z(t) + Lq(h) xi with
    xi ~ N(0, I3) from a ``numpy.random.Generator(PCG64(SeedSequence(seed)))``
    (``sway.transition_factor``): its statistics do not depend on the communication step.
    v0'' = X - 2 zeta_f Omega0 v0' - Omega0^2 v0. X is not differentiable, so v0''' does not
    exist: the jerk output is 0, and a CableCar FMU connected to it holds the acceleration
    over each step (first order in the step for the smooth part of the forcing). The start
    state is ``sway.initial_state`` (MODEL.md: v0 = 0, v0' = A0 Omega0, X = 0, that of the
    harmonic sway at t = 0 for phi = 0; ``sway_phase`` is not used).

The FMU state holds the filter state and the random generator's state, so a restored state
replays the same noise.
"""

from __future__ import annotations

import numpy as np

from building_sway import model, sway
from building_sway.params import SEED_MAX, SwayParams, check_sway_source, field_info

from .slave_base import SlaveBase, Var, parameter_vars

__all__ = ["BuildingSway", "PARAMETER_NAMES"]

#: The dataclass fields that are FMU parameters (every field of SwayParams).
PARAMETER_NAMES = tuple(name for name, meta in field_info().items() if meta["group"] == "sway")

class BuildingSway(SlaveBase):
    """Top-of-rope building sway, harmonic or narrow-band (FMI 2.0 co-simulation)."""

    description = ("Lateral sway v0(t) of a tall building at the top of a lift rope: harmonic, "
                   "or narrow-band random from the filter of Eq. (3.1) sampled exactly "
                   "(building_sway).")

    @classmethod
    def variables(cls) -> tuple[Var, ...]:
        params = parameter_vars(PARAMETER_NAMES) + (
            Var("seed", "Integer", "parameter", start=0,
                description="seed of the noise in narrowband mode: numpy Generator(PCG64("
                            f"SeedSequence(seed))) (valid range [0, {SEED_MAX}])"),
            Var("mode", "String", "parameter", start="harmonic",
                description="'harmonic' (A0 sin(Omega0 t + phi)) or 'narrowband' (filter of "
                            "Eq. 3.1 driven by white noise)"),
        )
        deps = tuple(n for n in PARAMETER_NAMES if n != "spectral_level") + ("mode",)
        outputs = tuple(Var(name, "Real", "output", unit=unit, description=text,
                            initial_dependencies=deps)
                        for name, unit, text in (
                            ("v0", "m", "lateral displacement at the top of the rope"),
                            ("v0_dot", "m/s", "its velocity"),
                            ("v0_ddot", "m/s2", "its acceleration"),
                            ("v0_dddot", "m/s3", "its jerk (0 in narrowband mode, where it "
                                                 "does not exist)"),
                            ("X", "m/s2", "excitation of the sway filter, Eq. (3.1)")))
        return params + outputs

    # --- set-up ------------------------------------------------------------------------------
    def _configure(self) -> None:
        values = self._values
        self._sway = SwayParams(**{name: values[name] for name in PARAMETER_NAMES})
        mode, _ = check_sway_source(values["mode"], values["seed"])
        self._mode = mode
        w0 = self._sway.omega0
        self._f1 = 2.0 * self._sway.filter_damping_ratio * w0  # 2 zeta_f Omega0
        self._f2 = w0 * w0
        self._factors: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        # alpha of Eq. (3.2); computing it checks pi S0 > zeta_f Omega0^3 A0^2
        self._alpha = sway.filter_alpha(self._sway) if mode == "narrowband" else None

    def _initialize(self) -> None:
        self._configure()
        if self._mode == "narrowband":
            self._z = sway.initial_state(self._sway).astype(float)
            self._rng = np.random.Generator(np.random.PCG64(
                np.random.SeedSequence(self._values["seed"])))
        else:
            self._z = None
            self._rng = None
        self._set_outputs(self._time)

    # --- stepping ------------------------------------------------------------------------------
    def _advance(self, t: float, h: float) -> None:
        if self._mode == "narrowband":
            phi, lq = self._factor(h)
            self._z = phi @ self._z + lq @ self._rng.standard_normal(3)
        self._set_outputs(t + h)

    def _factor(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        """(Phi, Lq) of the exact transition over h [s], cached for the step sizes in use.

        Masters compute steps as differences of communication points, so a constant step
        arrives with rounding noise in its last bits. The transition is computed for h
        rounded to 12 significant digits (a relative change below 1e-12): the result then
        depends on h alone, never on what the cache held, which keeps FMU-state replays
        bit-identical.
        """
        key = float(f"{h:.12g}")
        found = self._factors.get(key)
        if found is None:
            if len(self._factors) >= 8:
                self._factors.clear()
            found = sway.transition_factor(self._sway, key, self._alpha)
            self._factors[key] = found
        return found

    def _set_outputs(self, t: float) -> None:
        vals = self._values
        if self._mode == "harmonic":
            s = self._sway
            v0, v1, v2, v3 = (float(z) for z in model.harmonic_sway(
                s.sway_amplitude, s.omega0, s.sway_phase, t))
            x = self._f1 * v1
        else:
            v0, v1, x = (float(z) for z in self._z)
            v2 = x - self._f1 * v1 - self._f2 * v0
            v3 = 0.0
        vals["v0"], vals["v0_dot"], vals["v0_ddot"], vals["v0_dddot"], vals["X"] = \
            v0, v1, v2, v3, x

    # --- FMU state -----------------------------------------------------------------------------
    def _model_state(self) -> dict:
        if self._mode != "narrowband":
            return {}
        return {"z": [float(v) for v in self._z], "rng": self._rng.bit_generator.state}

    def _restore_model_state(self, data: dict) -> None:
        self._configure()
        if self._mode == "narrowband":
            z = np.array([float(v) for v in data["z"]])
            if z.shape != (3,):
                raise ValueError("the FMU state's filter state has the wrong length")
            rng = np.random.Generator(np.random.PCG64())
            rng.bit_generator.state = data["rng"]
            self._z, self._rng = z, rng
        else:
            self._z, self._rng = None, None
