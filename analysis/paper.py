"""The paper's figures as studies: one ``compute_*`` returning a result and one ``plot_*``
writing the PNG, per figure (Weber, Iwankiewicz, Kaczmarczyk 2019, Section 5)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from building_sway.deterministic import DeterministicResult, solve_deterministic
from building_sway.frequencies import FrequencyResult, crossing, natural_frequencies
from building_sway.params import Parameters
from building_sway.validation import output_grid

from . import plots

__all__ = ["Fig2", "compute_fig2", "plot_fig2", "compute_deterministic"]


@dataclass(frozen=True)
class Fig2:
    """Fig. 2: natural frequencies along the travel, and the crossing with f0."""

    freqs: FrequencyResult
    crossing: tuple[float, float] | None  # (t [s], L [m]) where omega_1 = Omega0


def compute_fig2(params: Parameters, *, t_end: float = 60.0, dt: float = 0.05) -> Fig2:
    """omega_1(t), omega_M(t) in Hz and the time/length where omega_1 = Omega0."""
    return Fig2(natural_frequencies(params, output_grid(t_end, dt)),
                crossing(params, t_end=t_end))


def plot_fig2(fig: Fig2, path: str | Path) -> Path:
    return plots.plot_frequencies(fig.freqs, path, crossing=fig.crossing)


def compute_deterministic(params: Parameters, *, t_end: float = 60.0,
                          dt: float = 0.05) -> DeterministicResult:
    """The deterministic response of Fig. 3 (harmonic sway)."""
    res = solve_deterministic(params, t_end=t_end, dt_output=dt)
    if not res.success:
        raise RuntimeError(res.message)
    return res


def peak(t: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """(time, value) of the largest |y|."""
    i = int(np.nanargmax(np.abs(y)))
    return float(t[i]), float(y[i])


# --- Figs. 3 and 4: deterministic vs EL means, EL variances -----------------------------

ZETAS_FIG3 = (0.001, 0.004, 0.01, 0.05)


@dataclass(frozen=True)
class Fig34:
    """Fig. 3 (deterministic response vs EL means) and Fig. 4 (EL variances)."""

    det: DeterministicResult
    el: dict  # zeta_f -> linearization.MomentResult


def compute_fig34(params: Parameters, *, zetas=ZETAS_FIG3, t_end: float = 60.0,
                  dt: float = 0.05) -> Fig34:
    from building_sway.moments.linearization import equivalent_linearization

    det = compute_deterministic(params, t_end=t_end, dt=dt)
    el = {}
    for z in zetas:
        res = equivalent_linearization(params.replace(filter_damping_ratio=z), t_end=t_end,
                                       dt_output=dt)
        if not res.success:
            raise RuntimeError(f"EL failed for zeta_f = {z}: {res.message}")
        el[z] = res
    return Fig34(det, el)


def plot_fig3(fig: Fig34, path) -> Path:
    f, axes = plots.figure(2, 1, sharex=True, figsize=(7.5, 5.6))
    for ax, s, unit in ((axes[0], "q1", "m"), (axes[1], "uM", "m")):
        ax.plot(fig.det.times, fig.det.value(s), color="k", lw=0.8, label="deterministic")
        for i, (z, res) in enumerate(fig.el.items()):
            ax.plot(res.times, res.mean(s), lw=0.9, color=f"C{i}", label=f"EL mean, $\\zeta_f$={z:g}")
        ax.set_ylabel(f"{s} [{unit}]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7, ncol=2)
    axes[1].set_xlabel("time t [s]")
    return plots.save(f, path)


def plot_fig4(fig: Fig34, path) -> Path:
    f, axes = plots.figure(2, 2, sharex=True, figsize=(9.0, 5.6))
    for ax, s, unit in zip(axes.flat, ("q1", "uM", "v0", "X"), ("m$^2$", "m$^2$", "m$^2$",
                                                                  "m$^2$/s$^4$")):
        for i, (z, res) in enumerate(fig.el.items()):
            ax.plot(res.times, res.variance(s), lw=0.9, color=f"C{i}", label=f"$\\zeta_f$={z:g}")
        if s == "v0":
            ax.axhline(fig.det.params.sway.sway_amplitude ** 2 / 2, color="k", ls=":", lw=0.8,
                       label="$A_0^2/2$")
        ax.set_ylabel(f"Var[{s}] [{unit}]")
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    for ax in axes[1]:
        ax.set_xlabel("time t [s]")
    return plots.save(f, path)


def fig34_columns(fig: Fig34) -> dict[str, np.ndarray]:
    """CSV data of Figs. 3-4: deterministic q1, uM and EL means and variances per zeta_f."""
    cols = {"time": fig.det.times, "det_q1": fig.det.value("q1"), "det_uM": fig.det.value("uM")}
    for z, res in fig.el.items():
        for s in ("q1", "uM", "v0", "X"):
            cols[f"el_zf{z:g}_mean_{s}"] = res.mean(s)
            cols[f"el_zf{z:g}_var_{s}"] = res.variance(s)
    return cols


# --- Figs. 5-8: EL vs Monte Carlo ------------------------------------------------------

@dataclass(frozen=True)
class MCComparison:
    """EL, Monte Carlo and the exact filter moments on one time grid (Figs. 5-8)."""

    zeta_f: float
    el: object  # linearization.MomentResult
    mc: object  # stats.EnsembleStatistics
    exact_var_v0: np.ndarray
    exact_var_x: np.ndarray
    el_seconds: float
    mc_seconds: float
    closure: object | None = None  # a higher-order moment closure on the same grid


def compute_mc_comparison(params: Parameters, *, zeta_f: float, n_samples: int, seed: int,
                          t_end: float = 60.0, progress=None, closure: bool = False
                          ) -> MCComparison:
    import time

    from building_sway import sway
    from building_sway.moments.linearization import equivalent_linearization
    from building_sway.montecarlo.engine import DEFAULT_DT, run_montecarlo

    p = params.replace(filter_damping_ratio=zeta_f)
    s = time.perf_counter()
    mc = run_montecarlo(p, n_samples=n_samples, seed=seed, dt=DEFAULT_DT, t_end=t_end,
                        dt_output=2 * DEFAULT_DT, progress=progress)
    mc_seconds = time.perf_counter() - s
    if not mc.success:
        raise RuntimeError(f"Monte Carlo failed for zeta_f = {zeta_f}: {mc.message}")
    s = time.perf_counter()
    el = equivalent_linearization(p, times=mc.times)
    el_seconds = time.perf_counter() - s
    if not el.success:
        raise RuntimeError(f"EL failed for zeta_f = {zeta_f}: {el.message}")
    _, cov = sway.mean_and_covariance(p.sway, mc.times)
    clo = None
    if closure:
        from building_sway.moments.closure import moment_closure

        clo = moment_closure(p, times=mc.times)
    return MCComparison(zeta_f, el, mc, cov[:, 0, 0], cov[:, 2, 2], el_seconds, mc_seconds, clo)


def _curves(cmp: MCComparison):
    mc, el = cmp.mc, cmp.el
    curves = [(f"Monte Carlo, {mc.n_samples} samples (+-2 SE)", mc.times, mc.labels, mc.means,
               mc.variances, mc.se_variances),
              ("Gaussian equivalent linearization", el.times, el.labels, el.means,
               el.variances, None)]
    if cmp.closure is not None:
        c = cmp.closure
        curves.append(("4th-order cumulant-neglect closure", c.times, c.labels, c.means,
                       c.variances, None))
    return curves


def plot_mc_means(cmp: MCComparison, path) -> Path:
    """Figs. 5 / 7: E[q1], E[uM] from EL vs Monte Carlo."""
    f, axes = plots.figure(2, 1, sharex=True, figsize=(7.5, 5.6))
    for ax, s in zip(axes, ("q1", "uM")):
        for i, (name, t, labels, mean, var, se) in enumerate(_curves(cmp)):
            k = list(labels).index(s)
            ax.plot(t, mean[:, k], lw=0.9, color=f"C{i}", label=name)
            if se is not None:
                sem = cmp.mc.se_means[:, k]
                ax.fill_between(t, mean[:, k] - 2 * sem, mean[:, k] + 2 * sem, color=f"C{i}",
                                alpha=0.2, lw=0)
        ax.set_ylabel(f"E[{s}] [m]")
        ax.grid(True, alpha=0.3)
    axes[0].set_title(f"$\\zeta_f$ = {cmp.zeta_f:g}", fontsize=10)
    axes[0].legend(fontsize=7)
    axes[1].set_xlabel("time t [s]")
    return plots.save(f, path)


def plot_mc_variances(cmp: MCComparison, path) -> Path:
    """Figs. 6 / 8: Var[q1], Var[uM], Var[v0], Var[X] from EL vs Monte Carlo (+ exact filter)."""
    f, axes = plots.figure(2, 2, sharex=True, figsize=(9.0, 5.8))
    for ax, s in zip(axes.flat, ("q1", "uM", "v0", "X")):
        for i, (name, t, labels, mean, var, se) in enumerate(_curves(cmp)):
            k = list(labels).index(s)
            ax.plot(t, var[:, k], lw=0.9, color=f"C{i}", label=name)
            if se is not None:
                ax.fill_between(t, var[:, k] - 2 * se[:, k], var[:, k] + 2 * se[:, k],
                                color=f"C{i}", alpha=0.2, lw=0)
        if s in ("v0", "X"):
            ex = cmp.exact_var_v0 if s == "v0" else cmp.exact_var_x
            ax.plot(cmp.mc.times, ex, color="k", ls=":", lw=0.9, label="exact (linear filter)")
        ax.set_ylabel(f"Var[{s}]")
        ax.grid(True, alpha=0.3)
    axes[0, 0].set_title(f"$\\zeta_f$ = {cmp.zeta_f:g}", fontsize=10)
    axes[0, 0].legend(fontsize=6)
    for ax in axes[1]:
        ax.set_xlabel("time t [s]")
    return plots.save(f, path)


def mc_columns(cmp: MCComparison) -> dict[str, np.ndarray]:
    """CSV data of Figs. 5-8: MC mean/var/SE, EL mean/var, exact filter variances."""
    mc, el = cmp.mc, cmp.el
    cols = {"time": mc.times}
    for s in mc.labels:
        cols[f"mc_mean_{s}"] = mc.mean(s)
        cols[f"mc_se_mean_{s}"] = mc.se_mean(s)
        cols[f"mc_var_{s}"] = mc.variance(s)
        cols[f"mc_se_var_{s}"] = mc.se_variance(s)
        cols[f"el_mean_{s}"] = el.mean(s)
        cols[f"el_var_{s}"] = el.variance(s)
        if cmp.closure is not None:
            cols[f"closure_mean_{s}"] = cmp.closure.mean(s)
            cols[f"closure_var_{s}"] = cmp.closure.variance(s)
    cols["exact_var_v0"] = cmp.exact_var_v0
    cols["exact_var_X"] = cmp.exact_var_x
    return cols
