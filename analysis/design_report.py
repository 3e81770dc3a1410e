"""The design report of one configuration, and the plots of design sweeps.

:func:`compute` evaluates one configuration by equivalent linearization (EL) and by a quick
Monte Carlo run (the same output grid); :func:`write` turns the result into ``report.md``
plus PNGs that an elevator engineer can read: the inputs, the resonance passage, the
response envelopes (mean +- 3 sd of the rope's mid-length displacement v_mid and of the car's
vertical displacement u_M), the probability that |v_mid| exceeds the clearance during the
run, and the methods with their limits, quantified by the EL-vs-Monte-Carlo comparison of
this very configuration. :func:`plot_sweep` draws the heat maps (two swept parameters) or
line plots (one) of :func:`building_sway.ensemble.sweep.run_sweep`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from building_sway import frequencies
from building_sway.ensemble import sweep
from building_sway.montecarlo.engine import MonteCarloSettings
from building_sway.params import Parameters, field_info
from building_sway.validation import positive
from building_sway.results import atomic_write_text, write_csv

from .plots import band, figure, save

__all__ = ["DesignReport", "compute", "comparison", "plot", "write", "plot_sweep"]


@dataclass(frozen=True)
class DesignReport:
    """Everything the design report shows.

    Attributes
    ----------
    params : Parameters
    clearance : float
        Clearance C [m] of the rope at mid-length.
    settings : MonteCarloSettings
        Output grid of both methods and the Monte Carlo step.
    crossing : (t [s], L [m]) or None
        omega_1 = f0 (resonance passage), :func:`building_sway.frequencies.crossing`.
    freqs : FrequencyResult
        omega_1(t), omega_M(t) on the output grid.
    el : building_sway.ensemble.sweep.ELResponse
    mc : building_sway.ensemble.sweep.MCResponse
    el_s, mc_s : float
        Wall times [s] of the two methods.
    backend : str
    """

    params: Parameters
    clearance: float
    settings: MonteCarloSettings
    crossing: tuple[float, float] | None
    freqs: frequencies.FrequencyResult
    el: sweep.ELResponse
    mc: sweep.MCResponse
    el_s: float
    mc_s: float
    backend: str


def compute(params: Parameters | None = None, *, clearance: float, n_samples: int = 2000,
            seed: int = 0, settings: MonteCarloSettings | None = None, backend=None,
            progress=None) -> DesignReport:
    """Evaluate one configuration by EL and Monte Carlo (``n_samples`` paths, ``seed``)."""
    params = Parameters() if params is None else params
    positive("clearance", clearance, "m")
    settings = MonteCarloSettings() if settings is None else settings
    t0 = time.perf_counter()
    el = sweep.el_response(params, settings.times)
    t1 = time.perf_counter()
    mc = sweep.mc_design_response(params, n_samples=n_samples, seed=seed, settings=settings,
                                  backend=backend, progress=progress)
    t2 = time.perf_counter()
    return DesignReport(params, float(clearance), settings,
                        frequencies.crossing(params, t_end=settings.t_end),
                        frequencies.natural_frequencies(params, settings.times), el, mc,
                        t1 - t0, t2 - t1,
                        "in-process" if backend is None else backend.describe())


# --- numbers ----------------------------------------------------------------------------------
def _at(times, t) -> int:
    return int(np.argmin(np.abs(np.asarray(times) - t)))


def comparison(rep: DesignReport) -> dict:
    """EL against Monte Carlo on this configuration: the numbers the report cites.

    Keys: ``times`` (comparison times [s]) with ``var_v_el``, ``var_v_mc``, ``se_var_v_mc``,
    ``var_u_el``, ``var_u_mc`` there; over t >= t_res (the whole run without a passage):
    ``v_ratio_min`` / ``v_ratio_max`` of Var[v_mid] EL/MC and their times ``t_v_min`` /
    ``t_v_max``, ``u_ratio_min`` and ``t_u_min`` for Var[u_M]; ``end_ratio`` (Var[v_mid] at
    the end), ``u_peak_ratio`` (peak Var[u_M] EL / peak MC), ``mean_peak_el`` /
    ``mean_peak_mc`` (peak |E[v_mid]|).
    """
    t = rep.settings.times
    var_v_el, var_v_mc = rep.el.envelope.sd_v ** 2, rep.mc.var[:, 0]
    var_u_el, var_u_mc = rep.el.envelope.sd_u ** 2, rep.mc.var[:, 1]
    t_end = float(t[-1])
    if rep.crossing is not None:
        tc = rep.crossing[0]
        marks = [tc - 10.0, tc - 5.0, tc] + list(np.arange(tc + 5.0, t_end, 5.0)) + [t_end]
    else:
        tc = 0.0
        marks = list(np.linspace(t_end / 6, t_end, 6))
    idx = sorted({_at(t, m) for m in marks if 0 < m <= t_end})
    after = np.nonzero(t >= tc)[0]
    with np.errstate(divide="ignore", invalid="ignore"):
        rv = var_v_el / var_v_mc
        ru = var_u_el / var_u_mc
    iv_min, iv_max = after[np.nanargmin(rv[after])], after[np.nanargmax(rv[after])]
    iu_min = after[np.nanargmin(ru[after])]
    return dict(
        times=t[idx], var_v_el=var_v_el[idx], var_v_mc=var_v_mc[idx],
        se_var_v_mc=rep.mc.se_var[idx, 0], var_u_el=var_u_el[idx], var_u_mc=var_u_mc[idx],
        v_ratio_min=float(rv[iv_min]), t_v_min=float(t[iv_min]),
        v_ratio_max=float(rv[iv_max]), t_v_max=float(t[iv_max]),
        u_ratio_min=float(ru[iu_min]), t_u_min=float(t[iu_min]),
        end_ratio=float(rv[-1]), u_peak_ratio=float(var_u_el.max() / var_u_mc.max()),
        mean_peak_el=float(np.abs(rep.el.envelope.mean_v).max()),
        mean_peak_mc=float(np.abs(rep.mc.envelope.mean_v).max()))


# --- plots ------------------------------------------------------------------------------------
def _resonance_line(ax, rep):
    if rep.crossing is not None:
        ax.axvline(rep.crossing[0], color="grey", lw=0.8, ls=":")


def plot_envelopes(rep: DesignReport, path) -> Path:
    """Mean +- 3 sd of v_mid and u_M over time, EL and Monte Carlo, with the clearance."""
    fig, axes = figure(2, 1, sharex=True, figsize=(7.5, 6.0))
    for ax, (label, unit, get) in zip(axes, (
            ("rope at mid-length $v_{mid}$", "m", lambda e: (e.mean_v, e.sd_v)),
            ("car vertical $u_M$", "m", lambda e: (e.mean_u, e.sd_u)))):
        for env, name, color in ((rep.el.envelope, "equivalent linearization", "C0"),
                                 (rep.mc.envelope, f"Monte Carlo ({rep.mc.n_samples})", "C3")):
            mean, sd = get(env)
            band(ax, env.times, mean, sd, f"{name}: mean $\\pm$ 3 sd", color, k=3.0)
        ax.set_ylabel(f"{label} [{unit}]")
        _resonance_line(ax, rep)
        ax.grid(True, alpha=0.3)
    for s in (1, -1):
        axes[0].axhline(s * rep.clearance, color="k", lw=0.9, ls="--",
                        label=f"clearance $\\pm${rep.clearance:g} m" if s > 0 else None)
    axes[0].legend(fontsize=7, loc="upper left")
    axes[1].set_xlabel("time t [s]")
    return save(fig, path)


def plot_variances(rep: DesignReport, path) -> Path:
    """Var[v_mid] and Var[u_M]: EL against Monte Carlo (+- 2 standard errors)."""
    fig, axes = figure(2, 1, sharex=True, figsize=(7.5, 5.6))
    t = rep.settings.times
    for j, (ax, name, el_var) in enumerate(zip(
            axes, ("Var[$v_{mid}$] [m$^2$]", "Var[$u_M$] [m$^2$]"),
            (rep.el.envelope.sd_v ** 2, rep.el.envelope.sd_u ** 2))):
        ax.plot(t, el_var, color="C0", lw=1.0, label="equivalent linearization")
        mc_var, se = rep.mc.var[:, j], rep.mc.se_var[:, j]
        ax.plot(t, mc_var, color="C3", lw=1.0, label="Monte Carlo")
        ax.fill_between(t, mc_var - 2 * se, mc_var + 2 * se, color="C3", alpha=0.2, lw=0)
        ax.set_ylabel(name)
        _resonance_line(ax, rep)
        ax.grid(True, alpha=0.3)
    axes[1].set_yscale("log")
    axes[1].set_ylim(bottom=max(1e-12, float(np.nanmax(rep.mc.var[:, 1])) * 1e-6))
    axes[0].legend(fontsize=8)
    axes[1].set_xlabel("time t [s]")
    return save(fig, path)


def plot_exceedance(rep: DesignReport, path) -> Path:
    """P(max_t |v_mid| > c) against the clearance c: Monte Carlo, EL + Rice, EL lower bound."""
    c = np.linspace(0.02, 1.1 * max(float(rep.mc.maxima.max()), 1.5 * rep.clearance), 120)
    p, se = rep.mc.p_exceed(c)
    fig, ax = figure(1, 1, figsize=(7.0, 4.0))
    ax.plot(c, p, color="C3", lw=1.2, label=f"Monte Carlo ({rep.mc.n_samples} paths)")
    ax.fill_between(c, p - 2 * se, p + 2 * se, color="C3", alpha=0.2, lw=0)
    ax.plot(c, rep.el.p_exceed(c), color="C0", lw=1.0,
            label="EL + Rice: 1 - exp(-E[N])")
    ax.plot(c, rep.el.p_exceed_lower(c), color="C0", lw=1.0, ls="--",
            label="EL: max$_t$ P(|$v_{mid}(t)$| > c) (lower bound)")
    ax.axvline(rep.clearance, color="k", lw=0.8, ls=":")
    ax.set_xlabel("clearance c [m]")
    ax.set_ylabel("P(|$v_{mid}$| > c during the run)")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return save(fig, path)


def plot(rep: DesignReport, out_dir) -> list[Path]:
    """All figures of the report into ``out_dir``."""
    from .plots import plot_frequencies

    out = Path(out_dir)
    return [plot_frequencies(rep.freqs, out / "frequencies.png", rep.crossing),
            plot_envelopes(rep, out / "envelopes.png"),
            plot_variances(rep, out / "variances.png"),
            plot_exceedance(rep, out / "exceedance.png")]


# --- the Markdown report ----------------------------------------------------------------------
def _inputs_table(params: Parameters) -> list[str]:
    default = Parameters().flat()
    rows = ["| parameter | symbol | value | unit | meaning |", "|---|---|---|---|---|"]
    for name, value in params.flat().items():
        meta = field_info()[name]
        mark = " **(changed)**" if value != default[name] else ""
        text = f"{value:g}" if isinstance(value, float) else str(value)
        rows.append(f"| `{name}` | {meta['symbol']} | {text}{mark} | {meta['unit']} | "
                    f"{meta['doc']} |")
    return rows


def _peak_rows(rep: DesignReport) -> list[str]:
    rows = ["| quantity | method | peak \\|mean\\| | at t, L | peak sd | at t, L | "
            "peak \\|mean\\| + 3 sd |", "|---|---|---|---|---|---|---|"]
    for q, name in (("v_mid", "rope at mid-length v_mid [m]"), ("uM", "car u_M [m]")):
        for env, method in ((rep.el.envelope, "EL"), (rep.mc.envelope, "Monte Carlo")):
            pk = env.peaks()
            mean, sd = (env.mean_v, env.sd_v) if q == "v_mid" else (env.mean_u, env.sd_u)
            rows.append(
                f"| {name} | {method} | {pk[f'peak_abs_mean_{q}']:.3g} | "
                f"{pk[f't_peak_abs_mean_{q}']:.1f} s, {pk[f'L_peak_abs_mean_{q}']:.0f} m | "
                f"{pk[f'peak_sd_{q}']:.3g} | {pk[f't_peak_sd_{q}']:.1f} s, "
                f"{pk[f'L_peak_sd_{q}']:.0f} m | {np.max(np.abs(mean) + 3 * sd):.3g} |")
    return rows


def _command(rep: DesignReport) -> str:
    default = Parameters().flat()
    sets = " ".join(f"--set {k}={v}" for k, v in rep.params.flat().items() if v != default[k])
    st = rep.settings
    parts = ["building-sway report", sets, f"--clearance {rep.clearance:g}",
             f"--samples {rep.mc.n_samples}", f"--seed {rep.mc.seed}",
             f"--t-end {st.t_end:g}"]
    if st.output_every != 1:
        parts.append(f"--dt-output {st.output_every * st.dt:.10g}")
    return " ".join(p for p in parts if p)


def markdown(rep: DesignReport) -> str:
    """The text of ``report.md``."""
    C = rep.clearance
    st = rep.settings
    p_mc, se_mc = rep.mc.p_exceed(C)
    n_el = float(rep.el.expected_crossings(C))
    p_el, p_lo = float(rep.el.p_exceed(C)), float(rep.el.p_exceed_lower(C))
    cmp_ = comparison(rep)
    f = rep.freqs
    lines = [f"# Design report: lift rope sway, clearance {C:g} m", "",
             f"**Probability that the rope at mid-length swings beyond +-{C:g} m during the "
             f"run (0-{st.t_end:g} s): {p_mc:.3f} +- {se_mc:.3f}** (Monte Carlo, "
             f"{rep.mc.n_samples} sample paths, 95 % interval {max(p_mc - 1.96 * se_mc, 0):.3f}"
             f"-{min(p_mc + 1.96 * se_mc, 1):.3f}). " + (
                 f"The Gaussian (equivalent-linearization) estimates bracket it: {p_lo:.3f} "
                 f"(lower bound) to {p_el:.3f} (Rice's formula); see section 5."
                 if p_lo <= p_mc <= p_el else
                 f"The Gaussian (equivalent-linearization) estimates, {p_lo:.3f} (lower "
                 f"bound) to {p_el:.3f} (Rice's formula), miss it: EL's variance errors "
                 "(section 5) dominate here; rely on the Monte Carlo figure."), "",
             "## 1. Inputs", "",
             "Narrow-band random building sway (Eqs. 3.1-3.3), the car travelling down from "
             f"L0 = {rep.params.profile.initial_length:g} m; parameters marked *changed* "
             "differ from the paper's case (Weber, Iwankiewicz, Kaczmarczyk 2019, Section 5).",
             "", *_inputs_table(rep.params), "",
             f"Output grid: every {st.output_every * st.dt:.4g} s to {st.t_end:g} s; Monte "
             f"Carlo step {st.dt:.4g} s (RK4, exact filter transition), seed {rep.mc.seed}.",
             "", "## 2. Resonance passage", ""]
    if rep.crossing is None:
        lines.append(f"The first rope mode does not fall to the sway frequency "
                     f"f0 = {rep.params.sway.sway_frequency_hz:g} Hz within the run "
                     f"(omega_1 from {f.rope_hz[0, 0]:.3f} to {f.rope_hz[-1, 0]:.3f} Hz).")
    else:
        lines.append(f"The first rope mode falls from {f.rope_hz[0, 0]:.2f} Hz to "
                     f"{f.rope_hz[-1, 0]:.3f} Hz and passes the sway frequency "
                     f"f0 = {rep.params.sway.sway_frequency_hz:g} Hz at **t = "
                     f"{rep.crossing[0]:.2f} s, rope length L = {rep.crossing[1]:.1f} m**. "
                     "The rope response builds up around and after this passage.")
    lines += ["", "![natural frequencies](frequencies.png)", "",
              "## 3. Response envelopes", "",
              "Mean +- 3 standard deviations of the rope's absolute lateral displacement at "
              "mid-length v_mid (Eq. 2.7: sum sin(n pi/2) q_n + (1 + Psi_L) v0 / 2) and of "
              "the car's vertical displacement u_M.", "", *_peak_rows(rep), "",
              "![envelopes](envelopes.png)", "",
              "## 4. Exceedance of the clearance", "",
              "| method | P(\\|v_mid\\| > C in the run) | note |", "|---|---|---|",
              f"| Monte Carlo, {rep.mc.n_samples} paths | {p_mc:.3f} +- {se_mc:.3f} (1 SE) | "
              "fraction of paths beyond +-C at some output time |",
              f"| EL + Rice's formula | {p_el:.3f} | 1 - exp(-E[N]), E[N] = {n_el:.3g} "
              "expected crossings of +-C |",
              f"| EL, single worst time | {p_lo:.3f} | max_t P(\\|v_mid(t)\\| > C): a lower "
              "bound |", "", "![exceedance](exceedance.png)", "",
              "## 5. Methods and their limits", "",
              "* **Equivalent linearization (EL)** replaces the non-linear rope-car coupling by "
              "the linear system that is best on average under a Gaussian state (Eqs. 4.3, "
              "4.17-4.19). It is fast (here "
              f"{rep.el_s:.2f} s) and gives means well, but variances only approximately.",
              f"  * Peak \\|E[v_mid]\\|: EL {cmp_['mean_peak_el']:.3g} m, Monte Carlo "
              f"{cmp_['mean_peak_mc']:.3g} m.",
              "  * **EL misses Var[v_mid] after the resonance passage**: from the passage to "
              f"the end of the run, EL/Monte Carlo ranges from {cmp_['v_ratio_min']:.2f} "
              f"(t = {cmp_['t_v_min']:.1f} s) to {cmp_['v_ratio_max']:.2f} (t = "
              f"{cmp_['t_v_max']:.1f} s); at t = {st.t_end:g} s EL gives "
              f"{cmp_['end_ratio']:.2f} times the Monte Carlo variance. EL's envelope is thus "
              "too narrow during the passage and too wide late in the run.",
              f"  * Var[u_M]: peak EL / peak Monte Carlo = {cmp_['u_peak_ratio']:.2f}, and "
              f"down to {cmp_['u_ratio_min']:.3g} at t = {cmp_['t_u_min']:.1f} s; u_M is "
              "driven by q^2, whose fluctuation the Gaussian closure under-represents when "
              "E[q] is small.",
              "", "| t [s] | Var[v_mid] EL [m^2] | Var[v_mid] MC [m^2] | EL / MC | "
              "Var[u_M] EL [m^2] | Var[u_M] MC [m^2] |", "|---|---|---|---|---|---|"]
    for i, t in enumerate(cmp_["times"]):
        lines.append(f"| {t:.1f} | {cmp_['var_v_el'][i]:.3g} | {cmp_['var_v_mc'][i]:.3g} +- "
                     f"{cmp_['se_var_v_mc'][i]:.2g} | "
                     f"{cmp_['var_v_el'][i] / cmp_['var_v_mc'][i]:.2f} | "
                     f"{cmp_['var_u_el'][i]:.3g} | {cmp_['var_u_mc'][i]:.3g} |")
    lines += ["", "![variances](variances.png)", "",
              "* **Rice's formula** (expected crossings of +-C by a Gaussian process with the "
              "EL mean, variance and their derivatives) with P = 1 - exp(-E[N]) treats the "
              "crossings as independent. The response near resonance is narrow-band: a path "
              "that exceeds C does so at several successive peaks, so E[N] counts it several "
              f"times and the estimate is conservative (here {p_el:.3f} against "
              f"{p_mc:.3f}). The single-time probability is a lower bound. Both inherit EL's "
              "variance errors.",
              "* **Monte Carlo** simulates the non-linear equations directly (RK4, exact "
              f"sampling of the sway filter) for {rep.mc.n_samples} sample paths ("
              f"{rep.mc_s:.1f} s, {rep.backend}); its only errors are the sampling error "
              "(the +- figures, one standard error) and the time step (for the paper's case "
              "the step error of every mean and variance curve is about 4e-4 of its peak at "
              "the default 1/28 s: `building_sway.montecarlo.engine.step_accuracy`). Exceedance is "
              "checked at the output times only; between them "
              "a path may exceed briefly, so the continuous-time probability is slightly "
              "higher. "
              + ("" if rep.mc.success else f"**Warning: {rep.mc.message}.**"),
              "* Both methods use the model of Weber et al. (2019) with the decisions of "
              "MODEL.md (sway shape Psi = 3 eta^2 - 2 eta^3, initial state, S0).", "",
              "## 6. Reproduce", "", "```", _command(rep), "```", ""]
    return "\n".join(lines)


def write(rep: DesignReport, out_dir) -> Path:
    """``report.md``, its PNGs and ``envelopes.csv`` into ``out_dir``; returns the report."""
    out = Path(out_dir)
    plot(rep, out)
    el, mc = rep.el.envelope, rep.mc.envelope
    write_csv(out / "envelopes.csv", {
        "time": el.times, "L": el.length, "mean_v_mid_el": el.mean_v, "sd_v_mid_el": el.sd_v,
        "mean_uM_el": el.mean_u, "sd_uM_el": el.sd_u, "mean_v_mid_mc": mc.mean_v,
        "sd_v_mid_mc": mc.sd_v, "mean_uM_mc": mc.mean_u, "sd_uM_mc": mc.sd_u})
    return atomic_write_text(out / "report.md", markdown(rep))


# --- sweep plots ------------------------------------------------------------------------------
_SWEEP_METRICS = {"p_exceed": ("P(|v_mid| > C)", "-"),
                  "peak_sd_v_mid": ("peak sd of v_mid", "m"),
                  "peak_abs_mean_v_mid": ("peak |mean| of v_mid", "m"),
                  "peak_sd_uM": ("peak sd of u_M", "m")}
_METHOD_NAMES = {"el": "equivalent linearization", "mc": "Monte Carlo"}


def _axis_label(ax_) -> str:
    sym = field_info()[ax_.name]["symbol"]
    return f"{sym} = {ax_.name} [{ax_.unit}]"


def plot_sweep(result: sweep.SweepResult, out_dir) -> list[Path]:
    """Heat maps (two swept parameters) or line plots (one) of the main sweep quantities,
    one PNG per quantity and method (``<quantity>_<method>.png``; one swept parameter:
    ``<quantity>.png`` with both methods). No plots for three or more axes."""
    out = Path(out_dir)
    cols = result.columns
    paths: list[Path] = []
    if len(result.axes) == 1:
        ax_ = result.axes[0]
        x = cols[ax_.name]
        for key, (title, unit) in _SWEEP_METRICS.items():
            present = [m for m in ("el", "mc") if f"{key}_{m}" in cols]
            if not present:
                continue
            fig, ax = figure(1, 1, figsize=(6.5, 3.6))
            for m in present:
                y = cols[f"{key}_{m}"]
                if key == "p_exceed" and m == "mc":
                    ax.errorbar(x, y, yerr=2 * cols["se_p_exceed_mc"], marker="o", ms=3,
                                capsize=2, lw=1.0, label=f"{_METHOD_NAMES[m]} ($\\pm$ 2 SE)")
                else:
                    name = "EL + Rice: 1 - exp(-E[N])" if key == "p_exceed" else \
                        _METHOD_NAMES[m]
                    ax.plot(x, y, marker="o", ms=3, lw=1.0, label=name)
            ax.set_xlabel(_axis_label(ax_))
            ax.set_ylabel(f"{title} [{unit}]" if unit != "-" else title)
            ax.set_title(f"{title}, clearance C = {result.clearance:g} m", fontsize=9)
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8)
            paths.append(save(fig, out / f"{key}.png"))
        return paths
    if len(result.axes) != 2:
        return paths
    ax1, ax2 = result.axes
    for key, (title, unit) in _SWEEP_METRICS.items():
        for m in ("el", "mc"):
            name = f"{key}_{m}"
            if name not in cols:
                continue
            grid = result.grid(name)
            fig, ax = figure(1, 1, figsize=(6.5, 5.0))
            mesh = ax.pcolormesh(np.asarray(ax1.values, float), np.asarray(ax2.values, float),
                                 grid.T, shading="nearest", cmap="viridis")
            cb = fig.colorbar(mesh, ax=ax)
            cb.set_label(f"{title} [{unit}]" if unit != "-" else title)
            if grid.size <= 144:
                lo, hi = np.nanmin(grid), np.nanmax(grid)
                for i, xv in enumerate(ax1.values):
                    for j, yv in enumerate(ax2.values):
                        bright = hi > lo and (grid[i, j] - lo) / (hi - lo) > 0.6
                        ax.text(xv, yv, f"{grid[i, j]:.2g}", ha="center", va="center",
                                fontsize=6, color="k" if bright else "w")
            ax.set_xlabel(_axis_label(ax1))
            ax.set_ylabel(_axis_label(ax2))
            ax.set_title(f"{title} ({_METHOD_NAMES[m]}), C = {result.clearance:g} m",
                         fontsize=9)
            paths.append(save(fig, out / f"{name}.png"))
    return paths
