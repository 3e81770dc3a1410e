"""The CableCar FMU slave: the non-linear N-mode cable-car model (Eq. 2.8) driven by the sway
at the top of the rope.

Inputs (held over a communication step as a cubic Taylor polynomial)::

    v0(t_k + s) = v0 + v0_dot s + v0_ddot s^2/2 + v0_dddot s^3/6       (0 <= s <= h)

and its first two derivatives feed ``model.mechanical_drift_into`` (u = [v0, v0', v0'']).
Why the jerk: holding the acceleration constant over a step delays the forcing by half a
step, a first-order error in the step h; with the jerk the polynomial is exact to O(h^4) in
v0 and O(h^2) in v0'', and the co-simulation error is second order (leave v0_dddot at 0 to
get the held-acceleration scheme).

Inside a step the state is integrated with the classical Runge-Kutta method (RK4) on equal
sub-steps no longer than the parameter ``max_substep``, restarted at every breakpoint of the
travel profile with the one-sided coefficients of the segment (``TravelProfile.intervals``).
RK4 is stable for the car's vertical mode (omega_M up to ~63 rad/s at L0) while
``max_substep * omega_M`` < 2.8; the default 0.005 s keeps it below 0.32, where the sub-step
error is far below the communication-step error of any practical step.

Outputs at a communication point are functions of the FMU's own state: the mechanical state,
the rope length L(t) and the first rope frequency, and -- for the mid-span displacement and
the top tension, which contain v0 -- the value of v0 that the input polynomial of the step
predicts at its end. So no output depends directly on an input (ModelStructure/Outputs
dependencies=""), and coupling the car to a sway model makes no algebraic loop. At the start
time the outputs use the input v0 set during initialization (InitialUnknowns list it).

The travel profile's time is the FMU's time (the profile starts at t = 0).

Compiled sub-steps: the RK4 loop of a step (sub-step times, the segment's kinematics
``profile.kinematics``, ``model.coefficients_into``, the input polynomial, ``model.mechanical_drift_into``)
runs as one numba function, :func:`_rk4_piece`, and the first rope frequency output as
:func:`_first_rope_frequency` (``model.rope_frequencies`` for one time), because a step of
many small array operations is dominated by the cost of calling them from Python (figures:
BENCHMARKS.md, "Co-simulation", "CableCar sub-steps").
They are compiled in memory, once per process and FMU build, when the first instance leaves
initialization (that call pays for the compilation and for importing numba), and never
cached on disk: the FMU's extracted folder is temporary and may be read-only, so numba's
cache there would never be reused, and its user-wide fallback would collect an entry for
every extraction. Without numba, when compiling fails, or with the environment variable
``BUILDING_SWAY_FMU_JIT=0``, the same functions run uncompiled. Every instance says which
(and why) in a message of status OK when it leaves initialization, which a host sees with
debug logging on.
"""

from __future__ import annotations

import bisect
import math
import os

import numpy as np

from building_sway import jit, model
from building_sway.errors import ParameterError
from building_sway.params import Parameters, field_info
from building_sway.profile import TravelProfile, kinematics
from building_sway.validation import positive

from .build_config import N_MODES
from .slave_base import SlaveBase, Var, parameter_vars

__all__ = ["CableCar", "PARAMETER_NAMES", "DEFAULT_MAX_SUBSTEP"]

#: The dataclass fields that are FMU parameters: every building, rope/car and profile field
#: (the sway parameters belong to the BuildingSway FMU).
PARAMETER_NAMES = tuple(name for name, meta in field_info().items()
                        if meta["group"] in ("building", "rope", "profile"))

#: Default cap on the RK4 sub-step [s].
DEFAULT_MAX_SUBSTEP = 0.005

_INPUTS = (("v0", "m", "lateral displacement of the building at the top of the rope"),
           ("v0_dot", "m/s", "its velocity"),
           ("v0_ddot", "m/s2", "its acceleration"),
           ("v0_dddot", "m/s3", "its jerk (0 holds the acceleration over each step)"))


def _rk4_piece(x, consts, n, seg_start, seg_length, seg_speed, seg_accel, a, b, t0,
               u0, u1, u2, u3, h_max):
    """RK4 over [a, b] inside one profile segment (``seg_*``: its ``Segment`` fields), inputs
    ``u0..u3`` relative to ``t0`` (the cubic Taylor polynomial of v0). Plain Python on the
    model's kernels: compiled with numba when available, run as it is otherwise."""
    n_sub = max(1, math.ceil((b - a) / h_max * (1.0 - 1e-12)))
    hs = (b - a) / n_sub
    m = 2 * n_sub + 1
    step = (b - a) / (m - 1)  # np.linspace(a, b, m): j * step + a, the last point b
    coef = np.empty((m, model.n_coefficients(n)))
    forcing = np.empty((m, 3))
    for j in range(m):
        t = j * step + a if j < m - 1 else b
        length, speed, accel = kinematics(t, seg_start, seg_length, seg_speed, seg_accel)
        model.coefficients_into(consts, n, length, speed, accel, coef[j])
        s = t - t0
        forcing[j, 0] = u0 + s * (u1 + s * (u2 / 2.0 + s * u3 / 6.0))
        forcing[j, 1] = u1 + s * (u2 + s * u3 / 2.0)
        forcing[j, 2] = u2 + s * u3
    size = x.shape[0]
    x = x.copy()
    y = np.empty(size)
    k1 = np.empty(size)
    k2 = np.empty(size)
    k3 = np.empty(size)
    k4 = np.empty(size)
    half = 0.5 * hs
    sixth = hs / 6.0
    for i in range(n_sub):
        j = 2 * i
        model.mechanical_drift_into(x, forcing[j], coef[j], k1)
        for e in range(size):
            y[e] = x[e] + half * k1[e]
        model.mechanical_drift_into(y, forcing[j + 1], coef[j + 1], k2)
        for e in range(size):
            y[e] = x[e] + half * k2[e]
        model.mechanical_drift_into(y, forcing[j + 1], coef[j + 1], k3)
        for e in range(size):
            y[e] = x[e] + hs * k3[e]
        model.mechanical_drift_into(y, forcing[j + 2], coef[j + 2], k4)
        for e in range(size):
            x[e] = x[e] + sixth * (k1[e] + 2.0 * (k2[e] + k3[e]) + k4[e])
    return x


def _first_rope_frequency(consts, n, L, V, a):
    """omega_1 [rad/s] at (L, V, a): ``model.rope_frequencies(params, L, V, a)[0]`` (the same
    ``model.coefficients_into`` with ``consts = model.physical_constants(params)``), scalar."""
    coef = np.empty(model.n_coefficients(n))
    model.coefficients_into(consts, n, L, V, a, coef)
    return np.sqrt(coef[model.coefficient_offsets(n)[1]])  # K_11, first of the block S


#: [(kernels, note)]: (compiled _rk4_piece, compiled _first_rope_frequency) or None, and
#: what was done (for the instances' log), once per process and FMU build.
_KERNELS: list = []


def _compiled_kernels():
    """``(kernels, note)``: :func:`_rk4_piece` and :func:`_first_rope_frequency` compiled with
    numba (once per process), or None (no numba, compiling failed, or
    ``BUILDING_SWAY_FMU_JIT=0``), and a note saying which and why."""
    if not _KERNELS:
        kernels, note = None, "uncompiled (BUILDING_SWAY_FMU_JIT=0)"
        if os.environ.get("BUILDING_SWAY_FMU_JIT", "1").strip() != "0":
            try:
                numba = jit.require_numba()  # registers the model's kernels with numba
                kernels = (
                    numba.njit("float64[::1](float64[::1], float64[::1], int64, "
                               + ", ".join(["float64"] * 12) + ")", cache=False)(_rk4_piece),
                    numba.njit("float64(float64[::1], int64, float64, float64, float64)",
                               cache=False)(_first_rope_frequency))
                note = f"compiled with numba {numba.__version__}"
            except Exception as exc:  # noqa: BLE001 - the numpy code is the fallback
                kernels = None
                why = (str(exc).strip().splitlines() or [""])[0]
                note = (f"uncompiled (numba cannot be imported: {why})"
                        if isinstance(exc, ImportError) else
                        f"uncompiled (compiling failed: {type(exc).__name__}: {why})")
        _KERNELS.append((kernels, note))
    return _KERNELS[0]


def _names(group: str) -> tuple[str, ...]:
    return tuple(n for n, meta in field_info().items() if meta["group"] == group)


def _outputs(n: int) -> tuple[Var, ...]:
    profile, building = _names("profile"), _names("building")
    out = []
    for r in range(1, n + 1):
        out.append(Var(f"q{r}", "Real", "output", unit="m",
                       description=f"generalised coordinate of rope sine mode {r}, Eq. (2.7)"))
    for r in range(1, n + 1):
        out.append(Var(f"q{r}_dot", "Real", "output", unit="m/s",
                       description=f"time derivative of q{r}"))
    out += [
        Var("uM", "Real", "output", unit="m",
            description="vertical displacement of the car, Eq. (2.4)"),
        Var("uM_dot", "Real", "output", unit="m/s", description="time derivative of uM"),
        Var("L", "Real", "output", unit="m", description="rope length L(t) (travel profile)",
            initial_dependencies=profile),
        Var("v_mid", "Real", "output", unit="m",
            description="absolute lateral displacement of the rope at mid-length v(L/2, t), "
                        "Eq. (2.7), with v0 predicted by the step's input polynomial",
            initial_dependencies=profile + building + ("v0",)),
        Var("omega1_hz", "Real", "output", unit="Hz",
            description="first rope natural frequency omega_1 / (2 pi), Eq. (4.18)",
            initial_dependencies=profile + ("rope_mass_per_length", "car_mass", "gravity")),
        Var("tension_top", "Real", "output", unit="N",
            description="dynamic rope tension EA e(t) at the top, Eq. (2.3) (the quasi-static "
                        "part (M + m L)(g - a) excluded)",
            initial_dependencies=profile + building + ("rope_axial_stiffness", "v0")),
    ]
    return tuple(out)


class CableCar(SlaveBase):
    """Lift rope and car in a swaying building (FMI 2.0 co-simulation)."""

    description = ("Lift rope of time-varying length with its car in a swaying building: the "
                   "non-linear N-mode model of Weber, Iwankiewicz & Kaczmarczyk (2019), "
                   "Eq. (2.8), driven by the sway v0(t) at the top of the rope (building_sway).")

    @classmethod
    def variables(cls) -> tuple[Var, ...]:
        params = tuple(Var(v.name, v.kind, v.causality,
                           start=N_MODES if v.name == "n_modes" else v.start, unit=v.unit,
                           description=v.description + (
                               f"; structural: this FMU is built for N = {N_MODES}"
                               if v.name == "n_modes" else ""))
                       for v in parameter_vars(PARAMETER_NAMES))
        params += (Var("max_substep", "Real", "parameter", start=DEFAULT_MAX_SUBSTEP, unit="s",
                       description="largest RK4 sub-step inside a communication step "
                                   "(valid range (0, inf))"),)
        # each input is the time derivative of the one before it (FMI "derivative"): a
        # master knows them for the Taylor data of one signal, v0
        inputs = tuple(Var(name, "Real", "input", start=0.0, unit=unit, description=text,
                           derivative_of=_INPUTS[i - 1][0] if i else "")
                       for i, (name, unit, text) in enumerate(_INPUTS))
        return params + inputs + _outputs(N_MODES)

    # --- set-up ------------------------------------------------------------------------------
    def _configure(self) -> None:
        """Derived objects from the parameter values (validated)."""
        self._configured_for = None  # until this succeeds
        values = self._values
        params = Parameters().replace(**{name: values[name] for name in PARAMETER_NAMES})
        if params.rope.n_modes != N_MODES:
            raise ParameterError(
                f"n_modes = {params.rope.n_modes!r} is invalid (structural parameter); valid "
                f"range: {N_MODES} (this FMU was built for N = {N_MODES}; build another with "
                f"building_sway.fmu.build_fmus(out_dir, n_modes={params.rope.n_modes}))")
        h_max = positive("max_substep", values["max_substep"], "s")
        self._params = params
        self._profile = TravelProfile(params.profile)
        self._consts = model.physical_constants(params)
        self._n = params.rope.n_modes
        self._h_max = float(h_max)
        kernels, self._kernel_note = _compiled_kernels()
        self._kernel, self._omega1 = kernels or (None, None)
        segments = self._profile.segments
        self._breakpoints = self._profile.breakpoints
        self._segment_starts = [float(sg.t_start) for sg in segments]
        self._configured_for = self._configuration_key()

    def _configuration_key(self) -> tuple:
        values = self._values
        return tuple(values[name] for name in PARAMETER_NAMES) + (values["max_substep"],)

    def _initialize(self) -> None:
        self._configure()
        self._log_info(f"RK4 sub-steps and omega1_hz {self._kernel_note}")
        self._x = [0.0] * model.mechanical_size(self._n)  # rope and car at rest (MODEL.md)
        self._set_outputs(self._time, np.asarray(self._x), float(self._values["v0"]))

    # --- stepping ------------------------------------------------------------------------------
    def _advance(self, t: float, h: float) -> None:
        vals = self._values
        u = (vals["v0"], vals["v0_dot"], vals["v0_ddot"], vals["v0_dddot"])
        x = np.asarray(self._x, dtype=float)
        kernel = self._kernel or _rk4_piece  # compiled, or the same function in numpy
        for seg, a, b in self._intervals(t, t + h):
            sg = self._profile.segments[seg]
            x = kernel(x, self._consts, self._n, float(sg.t_start), float(sg.length),
                       float(sg.speed), float(sg.accel), float(a), float(b), t,
                       float(u[0]), float(u[1]), float(u[2]), float(u[3]), self._h_max)
        if not np.all(np.isfinite(x)):
            raise FloatingPointError(
                f"the state became non-finite in the step [{t!r}, {t + h!r}] s (inputs "
                f"v0, v0_dot, v0_ddot, v0_dddot = {u})")
        self._x = x.tolist()
        v0_end = u[0] + h * (u[1] + h * (u[2] / 2.0 + h * u[3] / 6.0))
        self._set_outputs(t + h, x, v0_end)

    def _intervals(self, t0: float, t1: float):
        """``self._profile.intervals(t0, t1)``, without its array work when no breakpoint
        lies inside (t0, t1): then the one piece's segment is that of the midpoint,
        ``TravelProfile.segment_index`` (searchsorted side right, clipped) by bisection."""
        for bp in self._breakpoints:
            if t0 < bp < t1:
                return self._profile.intervals(t0, t1)
        starts = self._segment_starts
        i = bisect.bisect_right(starts, 0.5 * (t0 + t1)) - 1
        return ((min(max(i, 0), len(starts) - 1), t0, t1),)

    def _set_outputs(self, t: float, x: np.ndarray, v0: float) -> None:
        n, p, vals = self._n, self._params, self._values
        L, V, a = (float(z) for z in self._profile.evaluate(t))
        q = x[:n]
        for r in range(n):
            vals[f"q{r + 1}"] = float(x[r])
            vals[f"q{r + 1}_dot"] = float(x[n + r])
        vals["uM"] = float(x[2 * n])
        vals["uM_dot"] = float(x[2 * n + 1])
        vals["L"] = L
        vals["v_mid"] = float(model.mid_span_displacement(p, q, v0, L))
        if self._omega1 is None:
            omega1 = float(model.rope_frequencies(p, L, V, a)[0])
        else:
            omega1 = self._omega1(self._consts, n, L, V, a)
        vals["omega1_hz"] = omega1 / (2.0 * math.pi)
        vals["tension_top"] = float(model.top_tension(p, q, x[2 * n], v0, L))

    # --- FMU state -----------------------------------------------------------------------------
    def _model_state(self) -> dict:
        return {"x": list(self._x)}

    def _restore_model_state(self, data: dict) -> None:
        # rebuilding the parameters costs ~0.4 ms; a state of the same configuration (the
        # master's rollback) keeps the derived objects
        if getattr(self, "_configured_for", None) != self._configuration_key():
            self._configure()
        x = [float(v) for v in data["x"]]
        if len(x) != model.mechanical_size(self._n):
            raise ValueError("the FMU state's mechanical state has the wrong length")
        self._x = x
