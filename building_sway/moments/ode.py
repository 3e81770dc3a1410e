"""A compiled adaptive Runge-Kutta integrator (Dormand-Prince 5(4) with dense output) and
its piecewise driver over the travel profile.

Why not scipy: the moment equations are small systems (35 equations of equivalent
linearization for N = 1) whose compiled right-hand side is far cheaper than the Python work
``scipy.integrate.solve_ivp`` does per step. Here the *whole* loop -- stages, error control,
dense output onto the output grid, the restarts at the profile's breakpoints -- is numba
code (the timings against scipy: BENCHMARKS.md, ``bench/el_bench.py --scipy``).

Driving it piece by piece
-------------------------
The coefficients jump at the breakpoints of the travel profile (the acceleration switches),
so every solver restarts there and each piece sees one-sided coefficients.
:func:`dopri5_pieces` is that loop, once for every engine: before each piece it copies the
piece's row ``(t_start, t_end, L, V, a)`` (:meth:`building_sway.profile.TravelProfile.pieces`)
into an array the right-hand side reads through ``args`` and evaluates with
:func:`building_sway.profile.kinematics`; it carries the state and the step size across
pieces and stops at the first failure. :func:`solve_ivp_pieces` is the same loop over
scipy's ``solve_ivp`` (the reference paths, and Python right-hand sides).

How it is compiled and cached
-----------------------------
:func:`dopri5` and :func:`dopri5_pieces` are ``numba.njit(inline="always")`` and take the
right-hand side as their first argument. A caller writes a module-level
``@numba.njit(cache=True)`` function that calls ``dopri5_pieces(my_rhs, ...)`` with
``my_rhs`` a *global* jitted function: numba inlines the integrator into the caller and
resolves ``my_rhs`` statically, so the caller caches on disk (a jitted function passed as a
run-time *argument* of a cached function, or captured by a factory closure, would make numba
recompile in every process). The caller's disk cache must be stamped with this file too
(:func:`building_sway.jit.stamp_caches`). :func:`dopri5` can also be called directly from
Python with any jitted ``rhs`` (compiled per process; for tests).

Method
------
The Dormand-Prince pair (Dormand and Prince 1980) with local extrapolation (the 5th-order
solution advances), the first-same-as-last property, Shampine's quartic dense output
(Shampine 1986; the coefficients of scipy's ``RK45``) and Hairer's stabilised step-size
controller (Hairer, Norsett and Wanner, *Solving ODEs I*, 2nd ed., Sec. II.4 and the code
DOPRI5: safety 0.9, factors in [0.2, 10], beta = 0.04). The error norm is the RMS of
``err_i / (atol_i + rtol * max(|y_i|, |y_new_i|))``.

Status codes returned: 0 success, 1 too many steps, 2 step size underflow, 3 non-finite
right-hand side.
"""

from __future__ import annotations

import math

import numpy as np

from .. import jit

numba = jit.require_numba()

__all__ = ["dopri5", "dopri5_pieces", "solve_ivp_pieces", "STATUS_MESSAGES", "INTEGRATORS"]

#: The moment engines' integrators: ``"compiled"`` (:func:`dopri5_pieces` inside a cached
#: numba caller) and ``"scipy"`` (:func:`solve_ivp_pieces`).
INTEGRATORS = ("compiled", "scipy")

STATUS_MESSAGES = {
    0: "integration successful",
    1: "too many steps (max_steps reached)",
    2: "step size underflow",
    3: "non-finite values in the right-hand side or the solution",
}

# Dormand-Prince 5(4) tableau (Hairer-Norsett-Wanner Table II.5.2)
_C2, _C3, _C4, _C5 = 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0
_A21 = 1.0 / 5.0
_A31, _A32 = 3.0 / 40.0, 9.0 / 40.0
_A41, _A42, _A43 = 44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0
_A51, _A52, _A53, _A54 = 19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0
_A61, _A62, _A63, _A64, _A65 = (9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0,
                                -5103.0 / 18656.0)
_B1, _B3, _B4, _B5, _B6 = 35.0 / 384.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0
# error estimate y5 - y4 = h sum_j E_j k_j (k_7 = f(t + h, y5))
_E1, _E3, _E4, _E5, _E6, _E7 = (-71.0 / 57600.0, 71.0 / 16695.0, -71.0 / 1920.0,
                                17253.0 / 339200.0, -22.0 / 525.0, 1.0 / 40.0)
# Shampine's dense output: y(t + x h) = y + h sum_j k_j (P_j1 x + P_j2 x^2 + P_j3 x^3 + P_j4 x^4)
_P11, _P12, _P13, _P14 = (1.0, -8048581381.0 / 2820520608.0, 8663915743.0 / 2820520608.0,
                          -12715105075.0 / 11282082432.0)
_P32, _P33, _P34 = (131558114200.0 / 32700410799.0, -68118460800.0 / 10900136933.0,
                    87487479700.0 / 32700410799.0)
_P42, _P43, _P44 = (-1754552775.0 / 470086768.0, 14199869525.0 / 1410260304.0,
                    -10690763975.0 / 1880347072.0)
_P52, _P53, _P54 = (127303824393.0 / 49829197408.0, -318862633887.0 / 49829197408.0,
                    701980252875.0 / 199316789632.0)
_P62, _P63, _P64 = (-282668133.0 / 205662961.0, 2019193451.0 / 616988883.0,
                    -1453857185.0 / 822651844.0)
_P72, _P73, _P74 = (40617522.0 / 29380423.0, -110615467.0 / 29380423.0,
                    69997945.0 / 29380423.0)

_SAFETY, _FAC_MIN, _FAC_MAX, _BETA = 0.9, 0.2, 10.0, 0.04


@numba.njit(inline="always")
def _err_norm(err, y, y_new, rtol, atol):
    n = y.shape[0]
    acc = 0.0
    for i in range(n):
        sc = max(abs(y[i]), abs(y_new[i]))
        e = err[i] / (atol[i] + rtol * sc)
        acc += e * e
    return math.sqrt(acc / n)


@numba.njit(inline="always")
def dopri5(rhs, args, t0, t1, y0, t_out, y_out, i_out, rtol, atol, h_init, h_max, max_steps):
    """Integrate y' = rhs(t, y) from ``t0`` to ``t1`` and fill the output rows on the way.

    Parameters
    ----------
    rhs : numba-jitted function
        ``rhs(t, y, args, out)`` writes dy/dt at (t, y) into ``out`` (n,); returns nothing.
    args : tuple
        Passed to ``rhs`` unchanged (arrays in it are shared, so they may be scratch space).
    t0, t1 : float
        Interval [s], t1 > t0. The integrator lands exactly on ``t1``.
    y0 : ndarray (n,)
        State at ``t0``.
    t_out : ndarray (n_out,)
        Increasing output times; those in [t0, t1] from index ``i_out`` on are filled.
    y_out : ndarray (n_out, n)
        Output rows, written in place (dense output; row = y0 exactly at t = t0).
    i_out : int
        First output index not yet written.
    rtol : float
        Relative tolerance.
    atol : ndarray (n,)
        Absolute tolerances.
    h_init : float
        First step to try; <= 0 selects one automatically (Hairer's starting-step algorithm).
    h_max : float
        Largest step (inf for none).
    max_steps : int
        Largest number of attempted steps.

    Returns
    -------
    y : ndarray (n,)
        State at ``t1`` (or where the integration stopped).
    i_out : int
        First output index not written.
    status : int
        See :data:`STATUS_MESSAGES`.
    t : float
        Time reached [s].
    h : float
        Step size proposed for continuing [s].
    n_accepted, n_rejected, n_rhs : int
        Step and right-hand-side counts.
    """
    n = y0.shape[0]
    y = y0.copy()
    y_new = np.empty(n)
    tmp = np.empty(n)
    err = np.empty(n)
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    k5 = np.empty(n)
    k6 = np.empty(n)
    k7 = np.empty(n)
    t = t0
    status = 0
    n_acc = 0
    n_rej = 0
    n_rhs = 0
    rhs(t, y, args, k1)
    n_rhs += 1
    span = t1 - t0
    h = h_init
    if not h > 0.0:
        # Hairer's initial step: h0 from |y| / |f|, then h1 from an Euler step's curvature
        d0 = 0.0
        d1 = 0.0
        for i in range(n):
            sc = atol[i] + rtol * abs(y[i])
            d0 += (y[i] / sc) ** 2
            d1 += (k1[i] / sc) ** 2
        d0 = math.sqrt(d0 / n)
        d1 = math.sqrt(d1 / n)
        h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
        h0 = min(h0, span)
        for i in range(n):
            tmp[i] = y[i] + h0 * k1[i]
        rhs(t + h0, tmp, args, k2)
        n_rhs += 1
        d2 = 0.0
        for i in range(n):
            sc = atol[i] + rtol * abs(y[i])
            d2 += ((k2[i] - k1[i]) / sc) ** 2
        d2 = math.sqrt(d2 / n) / h0
        if d1 <= 1e-15 and d2 <= 1e-15:
            h1 = max(1e-6, h0 * 1e-3)
        else:
            h1 = (0.01 / max(d1, d2)) ** 0.2
        h = min(100.0 * h0, h1)
    h = min(h, h_max, span)
    h_min_floor = 16.0 * np.finfo(np.float64).eps
    facold = 1e-4
    last_rejected = False
    n_try = 0
    # outputs at exactly t0
    while i_out < t_out.shape[0] and t_out[i_out] <= t0:
        if t_out[i_out] == t0:
            for i in range(n):
                y_out[i_out, i] = y[i]
        i_out += 1
    while t < t1:
        if n_try >= max_steps:
            status = 1
            break
        n_try += 1
        if h < h_min_floor * max(abs(t), 1.0):
            status = 2
            break
        last = False
        if t + h >= t1 - 1e-12 * max(abs(t1), 1.0):
            h = t1 - t
            last = True
        # stages
        for i in range(n):
            tmp[i] = y[i] + h * _A21 * k1[i]
        rhs(t + _C2 * h, tmp, args, k2)
        for i in range(n):
            tmp[i] = y[i] + h * (_A31 * k1[i] + _A32 * k2[i])
        rhs(t + _C3 * h, tmp, args, k3)
        for i in range(n):
            tmp[i] = y[i] + h * (_A41 * k1[i] + _A42 * k2[i] + _A43 * k3[i])
        rhs(t + _C4 * h, tmp, args, k4)
        for i in range(n):
            tmp[i] = y[i] + h * (_A51 * k1[i] + _A52 * k2[i] + _A53 * k3[i] + _A54 * k4[i])
        rhs(t + _C5 * h, tmp, args, k5)
        for i in range(n):
            tmp[i] = y[i] + h * (_A61 * k1[i] + _A62 * k2[i] + _A63 * k3[i] + _A64 * k4[i]
                                 + _A65 * k5[i])
        t_new = t1 if last else t + h
        rhs(t_new, tmp, args, k6)
        for i in range(n):
            y_new[i] = y[i] + h * (_B1 * k1[i] + _B3 * k3[i] + _B4 * k4[i] + _B5 * k5[i]
                                   + _B6 * k6[i])
        rhs(t_new, y_new, args, k7)
        n_rhs += 6
        finite = True
        for i in range(n):
            err[i] = h * (_E1 * k1[i] + _E3 * k3[i] + _E4 * k4[i] + _E5 * k5[i] + _E6 * k6[i]
                          + _E7 * k7[i])
            if not (math.isfinite(err[i]) and math.isfinite(y_new[i])):
                finite = False
        if not finite:
            n_rej += 1
            h *= 0.25
            last_rejected = True
            if h < h_min_floor * max(abs(t), 1.0):
                status = 3
                break
            continue
        e = _err_norm(err, y, y_new, rtol, atol)
        if e <= 1.0:
            # accepted: dense output onto the grid, then advance
            while i_out < t_out.shape[0] and t_out[i_out] <= t_new:
                x = (t_out[i_out] - t) / h
                x2 = x * x
                x3 = x2 * x
                x4 = x3 * x
                q1 = _P11 * x + _P12 * x2 + _P13 * x3 + _P14 * x4
                q3 = _P32 * x2 + _P33 * x3 + _P34 * x4
                q4 = _P42 * x2 + _P43 * x3 + _P44 * x4
                q5 = _P52 * x2 + _P53 * x3 + _P54 * x4
                q6 = _P62 * x2 + _P63 * x3 + _P64 * x4
                q7 = _P72 * x2 + _P73 * x3 + _P74 * x4
                for i in range(n):
                    y_out[i_out, i] = y[i] + h * (q1 * k1[i] + q3 * k3[i] + q4 * k4[i]
                                                  + q5 * k5[i] + q6 * k6[i] + q7 * k7[i])
                i_out += 1
            t = t_new
            for i in range(n):
                y[i] = y_new[i]
                k1[i] = k7[i]
            n_acc += 1
            # stabilised (PI) step-size control, Hairer's DOPRI5
            fac11 = max(e, 1e-10) ** (0.2 - 0.75 * _BETA)
            fac = fac11 / facold ** _BETA
            fac = min(1.0 / _FAC_MIN, max(1.0 / _FAC_MAX, fac / _SAFETY))
            h_next = h / fac
            facold = max(e, 1e-4)
            if last_rejected:
                h_next = min(h_next, h)
            last_rejected = False
            h = min(h_next, h_max)
            if last:
                break
        else:
            n_rej += 1
            fac11 = e ** (0.2 - 0.75 * _BETA)
            h = h / min(1.0 / _FAC_MIN, fac11 / _SAFETY)
            last_rejected = True
    return y, i_out, status, t, h, n_acc, n_rej, n_rhs


@numba.njit(inline="always")
def dopri5_pieces(rhs, args, piece, pieces, z0, t_out, rtol, atol, max_steps):
    """Integrate y' = rhs(t, y) over consecutive pieces, restarting at each piece's start.

    Before piece ``s`` the row ``pieces[s]`` is copied into ``piece``, which ``rhs`` reads
    through ``args`` (e.g. the travel profile's L, V, a at the piece's start,
    :meth:`building_sway.profile.TravelProfile.pieces`); the piece is integrated over
    ``[pieces[s, 0], pieces[s, 1]]`` by :func:`dopri5`, continuing with the state and the
    step size the previous piece ended with. The integration stops at the first failure.

    Parameters
    ----------
    rhs : numba-jitted function
        ``rhs(t, y, args, out)`` as for :func:`dopri5`.
    args : tuple
        Passed to ``rhs``; holds ``piece`` when ``rhs`` needs the row of its piece.
    piece : ndarray (m,)
        Filled with the current row of ``pieces``.
    pieces : ndarray (n_pieces, m), m >= 2
        Rows ``(t_start, t_end, ...)`` [s], consecutive (``pieces[s, 1] == pieces[s + 1, 0]``).
    z0 : ndarray (n,)
        State at ``pieces[0, 0]``.
    t_out : ndarray (n_out,)
        Increasing output times [s].
    rtol : float
        Relative tolerance.
    atol : ndarray (n,)
        Absolute tolerances.
    max_steps : int
        Largest number of accepted steps over all pieces (each piece may attempt the rest).

    Returns
    -------
    y_out : ndarray (n_out, n)
        States at ``t_out`` (nan where not reached).
    status : int
        See :data:`STATUS_MESSAGES` (of the piece that stopped, or 0).
    t : float
        Time reached [s].
    n_accepted, n_rhs : int
        Accepted steps and right-hand-side evaluations over all pieces.
    """
    y_out = np.full((t_out.shape[0], z0.shape[0]), np.nan)
    z = z0.copy()
    i_out = 0
    h = 0.0
    status = 0
    n_acc = 0
    n_rhs = 0
    t = pieces[0, 0]
    for s in range(pieces.shape[0]):
        for k in range(pieces.shape[1]):
            piece[k] = pieces[s, k]
        z, i_out, status, t, h, na, nr, nf = dopri5(
            rhs, args, pieces[s, 0], pieces[s, 1], z, t_out, y_out, i_out, rtol, atol, h,
            np.inf, max_steps - n_acc)
        n_acc += na
        n_rhs += nf
        if status != 0:
            break
    return y_out, status, t, n_acc, n_rhs


def solve_ivp_pieces(rhs, cuts, z0, times, out, *, rtol, atol, method: str = "DOP853",
                     after_piece=None) -> tuple[int, float, str | None]:
    """Integrate y' = rhs(t, y, piece) with ``scipy.integrate.solve_ivp`` piece by piece.

    Piece ``k`` is ``[cuts[k], cuts[k + 1]]`` and starts from the state the previous one ended
    with; its output rows are the ``times`` it covers (the first piece includes its start, the
    others their end only: a time on a breakpoint belongs to the piece ending there, as in
    :func:`dopri5_pieces`). The integration stops at the first failure.

    Parameters
    ----------
    rhs : callable
        ``rhs(t, y, piece) -> dy/dt`` (``piece`` the index of the current piece).
    cuts : sequence of float
        Increasing piece boundaries [s], from ``times[0]`` to ``times[-1]``.
    z0 : ndarray (n,)
        State at ``cuts[0]``.
    times : ndarray (n_t,)
        Increasing output times [s].
    out : ndarray (n_t, n)
        Output rows, written in place where a piece succeeds.
    rtol, atol : float or ndarray
        ``solve_ivp`` tolerances.
    method : str
        ``solve_ivp`` method.
    after_piece : callable, optional
        ``after_piece(piece, sel)`` after each successful piece, ``sel`` the boolean mask of
        the output rows it wrote.

    Returns
    -------
    n_rhs : int
        Right-hand-side evaluations.
    t_reached : float
        Time reached [s].
    failure : str or None
        ``"scipy <method> failed at t = ... s: <reason>"``, or None on success.
    """
    from scipy.integrate import solve_ivp

    z = z0
    n_rhs, t_reached, failure = 0, float(cuts[0]), None
    for piece, (a, b) in enumerate(zip(cuts[:-1], cuts[1:])):
        sel = (times > a) & (times <= b) if piece > 0 else (times >= a) & (times <= b)
        t_eval = times[sel]
        if t_eval.size == 0 or t_eval[-1] != b:
            t_eval = np.append(t_eval, b)  # the end state of the piece starts the next one
        sol = solve_ivp(rhs, (a, b), z, method=method, rtol=rtol, atol=atol, t_eval=t_eval,
                        args=(piece,))
        n_rhs += sol.nfev
        t_reached = float(sol.t[-1])
        if not sol.success:
            failure = f"scipy {method} failed at t = {sol.t[-1]:.6g} s: {sol.message}"
            break
        out[sel] = sol.y.T[:int(np.count_nonzero(sel))]
        z = sol.y[:, -1]
        if after_piece is not None:
            after_piece(piece, sel)
    return n_rhs, t_reached, failure
