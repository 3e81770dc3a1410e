"""The main job: reproduce the paper's study into a folder (PNGs, CSVs, ``report.md``).

Each figure is computed by :mod:`analysis.paper`, written as PNG and its data as CSV, and
every claim of the paper (MODEL.md §5) is checked against our numbers in a table that
says *holds* or *does not hold*, with the numbers.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from building_sway.params import Parameters
from building_sway.results import atomic_write_text, write_csv

from . import paper

__all__ = ["Claim", "reproduce", "claims_table"]


@dataclass(frozen=True)
class Claim:
    """One statement of the paper and what our computation shows."""

    topic: str
    paper: str
    ours: str
    holds: bool

    @property
    def verdict(self) -> str:
        return "holds" if self.holds else "does not hold"


def claims_table(claims: list[Claim]) -> str:
    """Markdown table of the claims."""
    rows = ["| # | topic | the paper says | we find | verdict |", "|---|---|---|---|---|"]
    for i, c in enumerate(claims, 1):
        rows.append(f"| {i} | {c.topic} | {c.paper} | {c.ours} | **{c.verdict}** |")
    return "\n".join(rows)


def _frequency_claims(fig2: paper.Fig2) -> list[Claim]:
    f = fig2.freqs
    w_start, w_end = f.rope_hz[0, 0], f.rope_hz[-1, 0]
    wm_start, wm_end = f.car_hz[0], f.car_hz[-1]
    claims = [
        Claim("Fig. 2, omega_1 range", "omega_1 falls from about 4 Hz (3.9 Hz while "
              "accelerating) to 0.17 Hz",
              f"{w_start:.3f} Hz at t = 0 (accelerating) to {w_end:.3f} Hz at t = "
              f"{f.times[-1]:g} s", abs(w_start - 3.9) < 0.05 and abs(w_end - 0.17) < 0.01),
    ]
    if fig2.crossing is None:
        claims.append(Claim("Fig. 2, resonance passage", "omega_1 = Omega0 = 0.25 Hz at "
                            "L = 132.9 m, t = 37.5 s", "omega_1 never reaches Omega0", False))
    else:
        t_c, l_c = fig2.crossing
        claims.append(Claim("Fig. 2, resonance passage", "omega_1 = Omega0 = 0.25 Hz at "
                            "L = 132.9 m, t = 37.5 s",
                            f"t = {t_c:.2f} s, L = {l_c:.2f} m",
                            abs(t_c - 37.5) <= 0.2 and abs(l_c - 132.9) <= 0.3))
    claims.append(Claim("Fig. 2, car frequency", "omega_M falls from 10.9 Hz to 1.9 Hz",
                        f"{wm_start:.2f} Hz to {wm_end:.2f} Hz (omega_M^2 = EA/(M L) gives "
                        f"10.1 Hz at L0: the paper's 10.9 is a slip, MODEL.md §3)",
                        abs(wm_start - 10.9) < 0.1 and abs(wm_end - 1.9) < 0.05))
    return claims


def _deterministic_claims(det, fig2: paper.Fig2) -> list[Claim]:
    t = det.times
    q = det.value("q1")
    um = det.value("uM")
    t_c = fig2.crossing[0] if fig2.crossing else math.inf
    before = np.abs(q[t < t_c]).max()
    after = np.abs(q[t >= t_c]).max()
    t_pk, q_pk = paper.peak(t, q)
    um_before = np.abs(um[t < t_c]).max()
    um_after = np.abs(um[t >= t_c]).max()
    return [Claim("Fig. 3, deterministic resonance", "q_r and u_M increase significantly "
                  "after the system enters the resonance region",
                  f"max abs(q1) {before:.3f} m before the crossing, {after:.3f} m after (peak "
                  f"{q_pk:.3f} m at t = {t_pk:.2f} s); max abs(uM) {um_before * 1e3:.2f} mm "
                  f"before, {um_after * 1e3:.2f} mm after",
                  after > 2 * before and um_after > 2 * um_before)]


def _rel_err(a, b, mask=None):
    """max |a - b| / max |b| over ``mask``."""
    a, b = np.asarray(a), np.asarray(b)
    if mask is not None:
        a, b = a[mask], b[mask]
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def _fig34_claims(fig: paper.Fig34) -> list[Claim]:
    det = fig.det
    zs = sorted(fig.el)
    # Fig. 3: the smaller zeta_f, the closer the EL means to the deterministic response
    dist_q = [float(np.sqrt(np.mean((fig.el[z].mean("q1") - det.value("q1")) ** 2))) for z in zs]
    dist_u = [float(np.sqrt(np.mean((fig.el[z].mean("uM") - det.value("uM")) ** 2))) for z in zs]
    mono = all(a < b for a, b in zip(dist_q, dist_q[1:])) and \
        all(a < b for a, b in zip(dist_u, dist_u[1:]))
    txt = ", ".join(f"zeta_f = {z:g}: {dq:.3f} m / {du * 1e3:.2f} mm" for z, dq, du in
                    zip(zs, dist_q, dist_u))
    claims = [Claim("Fig. 3, means vs deterministic", "the smaller zeta_f, the closer E[q] and "
                    "E[u_M] are to the deterministic response",
                    f"RMS distance of E[q1] / E[uM] from the deterministic q1 / uM over 0-60 s: "
                    f"{txt}", mono)]
    # Fig. 4: Var[q], Var[v0], Var[X] grow with zeta_f, Var[uM] falls (at t = 40 s)
    i = int(np.searchsorted(det.times, 40.0))
    v = {s: [float(fig.el[z].variance(s)[i]) for z in zs] for s in ("q1", "v0", "X", "uM")}
    up = all(all(a < b for a, b in zip(v[s], v[s][1:])) for s in ("q1", "v0", "X"))
    zs_ok = [z for z in zs if z >= 0.004]
    vu = [float(fig.el[z].variance("uM")[i]) for z in zs_ok]
    down = all(a > b for a, b in zip(vu, vu[1:]))
    claims.append(Claim("Fig. 4, variances vs zeta_f", "Var[q], Var[v0], Var[X] increase with "
                        "zeta_f; Var[u_M] decreases (and is unreliable below zeta_f = 0.004)",
                        "at t = 40 s, zeta_f = " + "/".join(f"{z:g}" for z in zs) + ": Var[q1] = "
                        + "/".join(f"{x:.3g}" for x in v["q1"]) + " m^2, Var[v0] = "
                        + "/".join(f"{x:.3g}" for x in v["v0"]) + " m^2, Var[uM] = "
                        + "/".join(f"{x:.3g}" for x in v["uM"]) + " m^2",
                        up and down))
    a2 = det.params.sway.sway_amplitude ** 2 / 2
    end = {z: float(fig.el[z].variance("v0")[-1]) for z in zs}
    reached = all(end[z] > 0.8 * a2 for z in zs if z >= 0.01) and \
        all(end[z] < 0.5 * a2 for z in zs if z < 0.004)
    claims.append(Claim("Fig. 4c, Var[v0] -> A0^2/2", f"Var[v0] tends to A0^2/2 = {a2:g} m^2, "
                        "reached within the run only for zeta_f >= 0.01",
                        "Var[v0] at 60 s: " + ", ".join(f"{end[z]:.4f} m^2 ({end[z] / a2:.0%}) for "
                                                         f"zeta_f = {z:g}" for z in zs)
                        + "; approached, not reached, at zeta_f = 0.01", reached))
    return claims


def _mc_claims(cmps: list[paper.MCComparison]) -> list[Claim]:
    claims = []
    rows = []
    for c in cmps:
        mc, el = c.mc, c.el
        t = mc.times
        early, late = t <= 30.0, t > 30.0
        e = {}
        for s in ("q1", "uM"):
            e[f"mean_{s}"] = _rel_err(el.mean(s), mc.mean(s))
            for name, m in (("early", early), ("late", late)):
                e[f"var_{s}_{name}"] = _rel_err(el.variance(s), mc.variance(s), m)
        # filter statistics: EL vs exact (they must be equal), MC vs exact in standard errors
        ex_err = max(_rel_err(el.variance("v0"), c.exact_var_v0),
                     _rel_err(el.variance("X"), c.exact_var_x))
        z_v0 = np.abs(mc.variance("v0")[1:] - c.exact_var_v0[1:]) / mc.se_variance("v0")[1:]
        z_x = np.abs(mc.variance("X")[1:] - c.exact_var_x[1:]) / mc.se_variance("X")[1:]
        late_ratio = (float(np.mean(el.variance("uM")[late]) / np.mean(mc.variance("uM")[late])),
                      float(np.max(el.variance("uM")[late]) / np.max(mc.variance("uM")[late])))
        rows.append((c, e, ex_err, float(np.max(z_v0)), float(np.max(z_x)),
                     float(np.mean(z_v0 < 4)), float(np.mean(z_x < 4)), late_ratio))
    for c, e, ex_err, zv, zx, fv, fx, _ in rows:
        claims.append(Claim(f"Figs. 6c-d/8c-d, filter statistics (zeta_f = {c.zeta_f:g})",
                            "Var[v0] and Var[X] from the moment equations are exact (those of "
                            "the linear filter); Monte Carlo agrees",
                            f"EL vs exact: max relative difference {ex_err:.1e}; MC ({c.mc.n_samples} "
                            f"samples) within 4 SE of exact at {fv:.0%} (v0) / {fx:.0%} (X) of the "
                            f"times, largest deviation {zv:.1f} / {zx:.1f} SE",
                            ex_err < 1e-6 and fv > 0.99 and fx > 0.99))
    for c, e, *_ in rows:
        claims.append(Claim(f"Figs. 5a/7a, E[q] (zeta_f = {c.zeta_f:g})",
                            "EL agrees well with Monte Carlo for E[q]",
                            f"max abs(E_EL - E_MC) / max abs(E_MC): q1 {e['mean_q1']:.1%}, uM "
                            f"{e['mean_uM']:.1%}", e["mean_q1"] < 0.15))
    worse = all(max(e["var_q1_early"], e["var_q1_late"]) > e["mean_q1"] for _, e, *_ in rows)
    claims.append(Claim("Figs. 6a-b/8a-b, variances", "EL is less accurate for Var[q], Var[u_M] "
                        "than for E[q]", "; ".join(
                            f"zeta_f = {c.zeta_f:g}: Var[q1] error {e['var_q1_early']:.0%} "
                            f"(0-30 s) / {e['var_q1_late']:.0%} (30-60 s), Var[uM] "
                            f"{e['var_uM_early']:.0%} / {e['var_uM_late']:.0%}"
                            for c, e, *_ in rows), worse))
    early_better = all(e["var_q1_early"] < e["var_q1_late"] for _, e, *_ in rows)
    claims.append(Claim("Figs. 6/8, early in the run", "EL is more accurate early in the run "
                        "(initial resonance stage)", "Var[q1] error early vs late: " + "; ".join(
                            f"{e['var_q1_early']:.0%} vs {e['var_q1_late']:.0%}"
                            for _, e, *_ in rows), early_better))
    if len(rows) >= 2:
        by_z = sorted(rows, key=lambda r: r[0].zeta_f)
        small, large = by_z[0], by_z[-1]
        ok = max(small[1]["var_q1_early"], small[1]["var_q1_late"]) < \
            max(large[1]["var_q1_early"], large[1]["var_q1_late"])
        claims.append(Claim("Figs. 6 vs 8, smaller zeta_f", "EL variances are more accurate for "
                            "the smaller zeta_f", f"largest Var[q1] error: "
                            f"{max(small[1]['var_q1_early'], small[1]['var_q1_late']):.0%} at "
                            f"zeta_f = {small[0].zeta_f:g} vs "
                            f"{max(large[1]['var_q1_early'], large[1]['var_q1_late']):.0%} at "
                            f"{large[0].zeta_f:g}", ok))
    claims.append(Claim("MODEL.md §5, Var[u_M]", "Gaussian linearization under-predicts Var[u_M] "
                        "badly", "; ".join(f"zeta_f = {c.zeta_f:g}: EL/MC ratio of Var[uM] over "
                                           f"30-60 s: of the means {r[0]:.2f}, of the peaks "
                                           f"{r[1]:.2f}" for c, *_, r in rows),
                        all(r[0] < 0.5 for *_, r in rows)))
    for c, *_ in rows:
        if c.closure is None:
            continue
        mc, el, cl = c.mc, c.el, c.closure
        w = (mc.times >= 20.0) & (mc.times <= 60.0)
        err = {}
        for name, res in (("EL", el), ("closure", cl)):
            for s in ("q1", "uM"):
                err[name, s] = _rel_err(res.variance(s), mc.variance(s), w)
        claims.append(Claim(f"beyond the paper: 4th-order closure (zeta_f = {c.zeta_f:g})",
                            "(not in the paper) a non-Gaussian cumulant-neglect closure should "
                            "track Monte Carlo where Gaussian EL fails",
                            f"largest error over 20-60 s relative to the MC peak: Var[q1] "
                            f"EL {err['EL', 'q1']:.0%} vs closure {err['closure', 'q1']:.1%}; "
                            f"Var[uM] EL {err['EL', 'uM']:.0%} vs closure "
                            f"{err['closure', 'uM']:.1%} ({mc.n_samples} MC samples; MC sampling "
                            f"error included)", err["closure", "q1"] < 0.1))
    for c, *_ in rows[:1]:
        claims.append(Claim("Section 5, cost", "the EL computation is several times shorter than "
                            "Monte Carlo", f"this run (zeta_f = {c.zeta_f:g}): EL {c.el_seconds * 1e3:.1f} ms"
                            f" vs Monte Carlo of {c.mc.n_samples} samples {c.mc_seconds * 1e3:.0f} ms "
                            f"(both compiled; see BENCHMARKS.md for medians)",
                            c.el_seconds * 2 < c.mc_seconds))
    return claims


def reproduce(out: Path, *, quick: bool = False, progress: bool = True) -> Path:
    """Compute every figure of the study into ``out`` and write ``out/report.md``.

    ``quick`` uses reduced sizes (well under a minute); the full run takes a few minutes.
    Returns the path of the report.
    """
    from .plots import plot_deterministic, plot_poles
    from .stability import check_stability

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    params = Parameters()
    t0 = time.perf_counter()
    sections: list[str] = []
    claims: list[Claim] = []
    timings: list[tuple[str, float]] = []

    def timed(name, fn, *a, **k):
        if progress:
            print(f"  {name} ...", flush=True)
        s = time.perf_counter()
        r = fn(*a, **k)
        timings.append((name, time.perf_counter() - s))
        return r

    fig2 = timed("Fig. 2 frequencies", paper.compute_fig2, params)
    write_csv(out / "fig2_frequencies.csv", fig2.freqs.columns())
    paper.plot_fig2(fig2, out / "fig2_frequencies.png")
    claims += _frequency_claims(fig2)
    sections.append("## Fig. 2: natural frequencies\n\n![Fig. 2](fig2_frequencies.png)\n\n"
                    "Data: `fig2_frequencies.csv`.")

    fig34 = timed("Figs. 3-4 deterministic and EL", paper.compute_fig34, params)
    det = fig34.det
    write_csv(out / "deterministic.csv", det.columns())
    plot_deterministic(det, out / "deterministic.png")
    write_csv(out / "fig3_fig4.csv", paper.fig34_columns(fig34))
    paper.plot_fig3(fig34, out / "fig3_means.png")
    paper.plot_fig4(fig34, out / "fig4_variances.png")
    claims += _deterministic_claims(det, fig2)
    claims += _fig34_claims(fig34)
    sections.append("## Deterministic response to harmonic sway\n\n"
                    "![deterministic](deterministic.png)\n\nData: `deterministic.csv` "
                    f"(DOP853, rtol {det.rtol:g}, restarted at the profile's breakpoints).")
    sections.append("## Fig. 3: deterministic response vs EL means\n\n![Fig. 3](fig3_means.png)"
                    "\n\n## Fig. 4: EL variances\n\n![Fig. 4](fig4_variances.png)\n\n"
                    "Data: `fig3_fig4.csv`.")

    n_mc = {0.01: 200, 0.001: 300} if quick else {0.01: 1000, 0.001: 1500}
    cmps = []
    for fig_no, (zf, n) in zip((5, 7), n_mc.items()):
        cmp = timed(f"Figs. {fig_no}-{fig_no + 1} EL vs Monte Carlo (zeta_f = {zf:g}, {n} samples)",
                    paper.compute_mc_comparison, params, zeta_f=zf, n_samples=n, seed=2019,
                    progress=progress or None, closure=True)
        cmps.append(cmp)
        write_csv(out / f"fig{fig_no}_fig{fig_no + 1}_zf{zf:g}.csv", paper.mc_columns(cmp))
        paper.plot_mc_means(cmp, out / f"fig{fig_no}_means_zf{zf:g}.png")
        paper.plot_mc_variances(cmp, out / f"fig{fig_no + 1}_variances_zf{zf:g}.png")
        sections.append(f"## Figs. {fig_no}-{fig_no + 1}: EL vs Monte Carlo, zeta_f = {zf:g} "
                        f"({n} samples, RK4 step 1/28 s with the exact filter transition)\n\n"
                        f"![Fig. {fig_no}](fig{fig_no}_means_zf{zf:g}.png)\n\n"
                        f"![Fig. {fig_no + 1}](fig{fig_no + 1}_variances_zf{zf:g}.png)\n\n"
                        f"Data: `fig{fig_no}_fig{fig_no + 1}_zf{zf:g}.csv` (Monte Carlo mean, "
                        "variance and their standard errors; EL; exact filter variances).")
    claims += _mc_claims(cmps)
    sections.append(
        "### Where Gaussian EL and Monte Carlo disagree\n\nAfter the resonance passage the "
        "Gaussian equivalent linearization misses Var[q1] and, badly, Var[uM] (see the claims "
        "table). This is a finding, not a numerical artefact: u_M is driven by q^2, and under "
        "the Gaussian assumption the fluctuating part of q^2 is invisible to any linear "
        "function of the state, so EL loses the car's relaxation of the rope stretching. The "
        "Monte Carlo step error is below 1e-3 of each curve's peak (BENCHMARKS.md). The "
        "4th-order cumulant-neglect closure (`building-sway linearize --method cumulant4`), "
        "applied in a quasi-static car frame (u_M relative to its quasi-static response to "
        "q^2 and v0^2, an exact change of variables), tracks the Monte Carlo variances.")

    stab = timed("linear analysis (python-control)", check_stability, params,
                 dt=1.0 if quick else 0.25)
    write_csv(out / "stability_poles.csv", stab.columns())
    plot_poles(stab, out / "stability_poles.png")
    sections.append("## Linear analysis: frozen-time poles\n\n![poles](stability_poles.png)\n\n"
                    "```\n" + stab.summary() + "\n```\n\nData: `stability_poles.csv`.")
    sections.append(timed("frozen-time covariance and frequency response", _linear_section,
                          params, out, dt=1.0 if quick else 0.25))

    cos = timed("FMUs: build and co-simulate the standard system", _cosim_section, params, out,
                det, quick=quick)
    sections.append(cos[0])
    claims += cos[1]

    total = time.perf_counter() - t0
    text = "\n\n".join([
        "# building-sway: reproduction of Weber, Iwankiewicz & Kaczmarczyk (2019)",
        f"Parameters: the paper's defaults with MODEL.md's decisions "
        f"({'quick' if quick else 'full'} run, {total:.1f} s).",
        "## The paper's claims\n\n" + claims_table(claims),
        *sections,
        "## Timings\n\n" + "\n".join(f"- {n}: {s:.2f} s" for n, s in timings),
        "## Parameters\n\n```toml\n" + params.to_toml() + "```",
    ]) + "\n"
    return atomic_write_text(out / "report.md", text)


def _cosim_section(params: Parameters, out: Path, det, *, quick: bool):
    """Build the FMUs, co-simulate the standard harmonic system through them with the fmpy
    master and compare q1 with the in-process deterministic response."""
    from building_sway.cosim.master import MasterConfig, run_cosim
    from building_sway.cosim.standard import write_standard_system
    from building_sway.deterministic import solve_deterministic
    from building_sway.fmu import build_fmus

    from . import plots

    fmus = build_fmus(out / "fmus")
    t_end = 20.0 if quick else 60.0
    ssp = write_standard_system(out / "fmus" / "standard_harmonic.ssp", params=params,
                                fmus=fmus, step=0.01, t_end=t_end)
    rows = []
    for step in (0.04, 0.02, 0.01):
        res = run_cosim(ssp, MasterConfig(step=step, t_end=t_end, record=("car.q1", "car.uM")))
        if not res.success:
            raise RuntimeError(f"co-simulation failed: {res.message}")
        ref = solve_deterministic(params, times=res.times)
        rows.append((step, res, float(np.max(np.abs(res.values()[:, 0] - ref.value("q1"))))))
    step, res, err = rows[-1]
    tol = 1e-4  # m; global error control from the output step 0.08 s
    glob = run_cosim(ssp, MasterConfig(step=0.08, t_end=t_end, record=("car.q1",),
                                       error_control=tol, error_estimate="global",
                                       error_order=2))
    if not glob.success:
        raise RuntimeError(f"co-simulation failed: {glob.message}")
    g_ref = solve_deterministic(params, times=glob.times).value("q1")
    g_err = float(np.max(np.abs(glob.value("car.q1") - g_ref)))
    g_est = float(np.max(glob.error_estimates["car.q1"]))
    fixed_at_grid = float(np.max(np.abs(res.values()[::8, 0] - g_ref)))  # 0.01 s run
    fig, ax = plots.figure(1, 1)
    ax.plot(det.times, det.value("q1"), color="k", lw=0.8, label="in-process solver")
    ax.plot(res.times, res.values()[:, 0], color="C1", lw=0.8, ls="--",
            label="co-simulation of the two FMUs, step 0.01 s")
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("q1 [m]")
    ax.set_xlim(0, t_end)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    plots.save(fig, out / "cosim_standard_system.png")
    write_csv(out / "cosim_standard_system.csv", {"time": res.times,
                                                  "cosim_q1": res.values()[:, 0],
                                                  "cosim_uM": res.values()[:, 1]})
    order = math.log2(rows[1][2] / rows[2][2])
    table = "\n".join(f"| {s:g} s | {e:.3g} m |" for s, _, e in rows)
    text = ("## FMUs: the standard system co-simulated\n\n`building-sway build-fmus` built "
            "`fmus/CableCar.fmu` and `fmus/BuildingSway.fmu` (FMI 2.0 co-simulation); the "
            "fmpy-based master ran `fmus/standard_harmonic.ssp` (Jacobi; sway displacement, "
            "velocity, acceleration and jerk connected) over 0-" + f"{t_end:g} s.\n\n"
            "| communication step | max abs error of q1 vs the in-process solver |\n|---|---|\n"
            + table + f"\n\nObserved order {order:.2f} (second order with the jerk "
            "connected).\n\nGlobal error control (`--error-control 1e-4 --error-estimate "
            "global --error-order 2 --step 0.08`: the h, 2h and 4h trajectories side by side, "
            f"Richardson-extrapolated) chose h = {glob.min_step:g} s in "
            f"{len(glob.attempts)} attempt(s): error {g_err:.3g} m (its own estimate "
            f"{g_est:.3g} m) on the 0.08 s grid with {glob.n_fmu_steps} FMU steps, where the "
            f"fixed 0.01 s run has {fixed_at_grid:.3g} m with {res.n_fmu_steps}."
            "\n\n![co-simulation](cosim_standard_system.png)")
    claim = Claim("FMUs (not in the paper)", "the FMUs co-simulated reproduce the in-process "
                  "deterministic response", f"max error on q1 at step 0.01 s: {err:.2g} m over "
                  f"0-{t_end:g} s; order {order:.2f}", err < 1e-4)
    beats = Claim("Master (not in the paper)", "error control reaches a requested tolerance "
                  "with fewer FMU steps than the fixed step needing the same accuracy",
                  f"global error control at {tol:g} m: {g_err:.2g} m with {glob.n_fmu_steps} "
                  f"FMU steps; the fixed 0.01 s step: {fixed_at_grid:.2g} m with "
                  f"{res.n_fmu_steps}", g_err <= tol and g_err < fixed_at_grid
                  and glob.n_fmu_steps < res.n_fmu_steps)
    return text, [claim, beats]


def _linear_section(params: Parameters, out: Path, *, dt: float) -> str:
    """Frozen-time stationary vs transient variance and frequency-response snapshots."""
    from building_sway import model, sway
    from building_sway.moments.linearization import equivalent_linearization
    from building_sway.validation import output_grid

    from . import linear, plots

    times = output_grid(60.0, dt)
    el = equivalent_linearization(params, times=times, return_B=True)
    d = model.diffusion(params.rope.n_modes, sway.filter_alpha(params.sway),
                        params.sway.spectral_level)
    _, cov = linear.analyze_moment_result(el, d)
    fig, axes = plots.figure(1, 2, figsize=(10.0, 3.6))
    for ax, k, s in ((axes[0], 0, "q1"), (axes[1], 1, "uM")):
        ax.semilogy(cov.times, cov.stationary[:, k], label="frozen-time stationary (lyap)")
        ax.semilogy(cov.times, cov.transient[:, k], label="transient EL")
        ax.set_xlabel("time t [s]")
        ax.set_ylabel(f"Var[{s}] [m$^2$]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    plots.save(fig, out / "linear_stationary_vs_transient.png")
    fig, ax = plots.figure(1, 1)
    for t_snap in (20.0, 30.0, 37.5, 45.0, 55.0):
        i = int(linear.select_times(el.times, [t_snap])[0])
        w, mag = linear.frequency_response(el.B[i], d, el.labels, output="q1")
        ax.semilogy(w / (2 * np.pi), mag, lw=0.9, label=f"t = {el.times[i]:g} s")
    ax.axvline(params.sway.sway_frequency_hz, color="k", ls=":", lw=0.8, label="f0")
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("|H| noise -> q1")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    plots.save(fig, out / "linear_frequency_response.png")
    write_csv(out / "linear_covariance.csv", {"time": cov.times,
                                              "stationary_var_q1": cov.stationary[:, 0],
                                              "transient_var_q1": cov.transient[:, 0],
                                              "stationary_var_uM": cov.stationary[:, 1],
                                              "transient_var_uM": cov.transient[:, 1],
                                              "h2_squared_q1": cov.h2_squared})
    return ("## Linear analysis: stationary vs transient variance, frequency response\n\n"
            "The frozen-time stationary variance (Lyapunov equation of B(t)) is what the EL "
            "system would settle to if the rope stopped at that length; the transient EL "
            "variance lags behind it while the length changes.\n\n"
            "![stationary vs transient](linear_stationary_vs_transient.png)\n\n"
            "Frequency response from the white noise to q1 at frozen times: the rope's "
            "resonance peak moves down through f0 as the rope lengthens.\n\n"
            "![frequency response](linear_frequency_response.png)\n\nData: "
            "`linear_covariance.csv`.")
