"""Plotting helpers (matplotlib, Agg back-end, atomic PNG writes)."""

from __future__ import annotations

import io
from pathlib import Path

from building_sway.results import atomic_write_bytes

__all__ = ["figure", "save", "plot_frequencies", "plot_deterministic"]


def figure(nrows: int = 1, ncols: int = 1, **kw):
    """A new figure and axes (Agg back-end, no screen needed)."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    kw.setdefault("figsize", (7.0, 2.6 * nrows + 0.6))
    kw.setdefault("constrained_layout", True)
    return plt.subplots(nrows, ncols, **kw)


def save(fig, path: str | Path) -> Path:
    """Write the figure as PNG atomically and close it."""
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120)
    plt.close(fig)
    return atomic_write_bytes(path, buf.getvalue())


def plot_frequencies(res, path, crossing=None):
    """Fig. 2: omega_r(t) and omega_M(t) [Hz], with the sway frequency f0."""
    fig, ax = figure(1, 1)
    for r in range(res.rope_hz.shape[1]):
        ax.plot(res.times, res.rope_hz[:, r], label=f"rope mode {r + 1}, $\\omega_{r + 1}/2\\pi$")
    ax.plot(res.times, res.car_hz, label="car, $\\omega_M/2\\pi$")
    f0 = res.params.sway.sway_frequency_hz
    ax.axhline(f0, color="k", lw=0.8, ls="--", label=f"sway $f_0$ = {f0:g} Hz")
    if crossing is not None:
        ax.axvline(crossing[0], color="grey", lw=0.8, ls=":")
        ax.annotate(f"t = {crossing[0]:.2f} s\nL = {crossing[1]:.1f} m",
                    (crossing[0], f0), xytext=(8, 20), textcoords="offset points", fontsize=8)
    ax.set_yscale("log")
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("frequency [Hz]")
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    return save(fig, path)


def plot_deterministic(res, path):
    """Deterministic response: q_r(t) and u_M(t)."""
    fig, axes = figure(2, 1, sharex=True)
    n = res.params.rope.n_modes
    for r in range(1, n + 1):
        axes[0].plot(res.times, res.value(f"q{r}"), lw=0.8, label=f"$q_{r}$")
    axes[0].set_ylabel("rope modal amplitude [m]")
    axes[0].legend(fontsize=8)
    axes[1].plot(res.times, res.value("uM"), lw=0.8, color="C3")
    axes[1].set_ylabel("car $u_M$ [m]")
    axes[1].set_xlabel("time t [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    return save(fig, path)


def band(ax, t, mean, sd, label, color, k: float = 1.0):
    """Mean curve with a +-k sd band."""
    ax.plot(t, mean, color=color, lw=0.9, label=label)
    ax.fill_between(t, mean - k * sd, mean + k * sd, color=color, alpha=0.15, lw=0)
    return ax



def plot_poles(report, path):
    """Natural frequency [Hz] and damping ratio of every tracked frozen-time pole vs time,
    one column per linear system (EL B(t); deterministic Jacobian)."""
    checks = report.checks
    fig, axes = figure(2, len(checks), sharex=True, squeeze=False,
                       figsize=(6.0 * len(checks), 5.6))
    for j, c in enumerate(checks):
        fp = c.poles
        for k, name in enumerate(fp.names):
            if "(-)" in name:
                continue  # the conjugate curve carries the same frequency and damping
            lw = 1.2 if not name.startswith("filter") else 0.8
            axes[0, j].plot(fp.times, fp.wn[:, k] / (2 * 3.141592653589793), lw=lw,
                            label=name.replace(" (+)", ""))
            axes[1, j].plot(fp.times, fp.zeta[:, k], lw=lw, label=name.replace(" (+)", ""))
        axes[1, j].axhline(c.min_damping, color="k", ls=":", lw=0.8, label="threshold")
        axes[0, j].set_yscale("log")
        axes[0, j].set_title({"el": "equivalent linearization B(t)",
                              "det": "Jacobian along the harmonic response"}.get(c.name, c.name),
                             fontsize=10)
        axes[0, j].set_ylabel("natural frequency [Hz]")
        axes[1, j].set_ylabel("damping ratio [-]")
        axes[1, j].set_xlabel("time t [s]")
        axes[1, j].set_ylim(-0.01, 0.06)
        for ax in axes[:, j]:
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7)
    return save(fig, path)


def plot_moments(curves, path, states=("q1", "uM")):
    """Means (top row) and variances (bottom row) of ``states`` for several methods.

    ``curves``: list of ``(name, times, labels, mean, var, se_var or None)``; a Monte Carlo
    curve with standard errors gets a +-2 SE band on its variance.
    """
    fig, axes = figure(2, len(states), sharex=True, squeeze=False,
                       figsize=(5.0 * len(states), 5.4))
    units = {"q1": "m", "uM": "m", "v0": "m", "X": "m/s$^2$"}
    for j, s in enumerate(states):
        for i, (name, t, labels, mean, var, se_var) in enumerate(curves):
            k = list(labels).index(s)
            axes[0, j].plot(t, mean[:, k], lw=0.9, color=f"C{i}", label=name)
            axes[1, j].plot(t, var[:, k], lw=0.9, color=f"C{i}", label=name)
            if se_var is not None:
                axes[1, j].fill_between(t, var[:, k] - 2 * se_var[:, k],
                                        var[:, k] + 2 * se_var[:, k], color=f"C{i}",
                                        alpha=0.2, lw=0)
        u = units.get(s, "")
        axes[0, j].set_ylabel(f"E[{s}] [{u}]")
        axes[1, j].set_ylabel(f"Var[{s}] [{u}$^2$]" if u else f"Var[{s}]")
        axes[1, j].set_xlabel("time t [s]")
        for ax in axes[:, j]:
            ax.grid(True, alpha=0.3)
        axes[0, j].legend(fontsize=7)
    return save(fig, path)
