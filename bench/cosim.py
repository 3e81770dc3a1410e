"""Benchmark of the co-simulation master (building_sway.cosim) on fmpy; prints one JSON object.

Case: the deterministic (harmonic-sway) standard system, BuildingSway -> CableCar FMUs,
t in [0, 60] s, communication step 0.01 s (6000 macro steps), Jacobi, recording the four
mechanical outputs q1, q1_dot, uM, uM_dot; beside it, in the same process, the in-process
deterministic solver (``solve_deterministic``, DOP853) on the same output grid.

The cost per macro step is split into
* ``fmi_layer_us``: the master (exchange, divergence check, recording), fmpy's ctypes
  calls, pythonfmu's C++ wrapper and the slaves' Python adapter (``fmu_src/slave_base.py``:
  argument checks, variable access), measured directly: the same run with the slaves'
  ``_advance`` (the model's work) replaced by a no-op -- every pythonfmu FMU runs in the
  host's interpreter, so the bench can patch the classes the FMUs loaded;
* ``model_us`` = total - FMI layer: the model's own work (the CableCar's RK4 sub-steps with
  the model core, the BuildingSway's sway evaluation); ``model_us_timed`` cross-checks it by
  timing ``_advance`` inside a normal run.
``fmi_layer_split_us`` splits the layer into the slaves' Python methods (timed, with about
0.1 us of timing overhead per call) and the rest (master + fmpy ctypes + pythonfmu C++).
Times are the minimum of ``--repeats`` runs (the machine may be shared).

Bounds with trivial FMUs (no model work): the per-call cost of fmi2DoStep / fmi2GetReal /
fmi2SetReal through fmpy's ctypes functions on the C Probe FMU (the ctypes floor) and on the
pythonfmu LinearLag FMU (plus pythonfmu), the master's macro step on a pair of each, and
libcosim's fixed-step loop (libcosimpy) on the same LinearLag pair and on the standard
system. Target: the FMI layer adds at most 15 us per macro step for the two-FMU system.

Usage: ``python bench/cosim.py [--repeats 3] [--t-end 60] [--no-libcosim]``
"""

from __future__ import annotations

import _common  # noqa: F401 - first: one BLAS thread, the checkout on sys.path

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from ctypes import c_double, c_uint
from pathlib import Path


H = 0.01
TARGET_US = 15.0
RECORD = ("car.q1", "car.q1_dot", "car.uM", "car.uM_dot")


class _Patch:
    """Replace methods of classes, and put them back (context manager)."""

    def __init__(self):
        self._saved: list[tuple[type, str, object]] = []

    def set(self, cls, name: str, value) -> None:
        self._saved.append((cls, name, cls.__dict__.get(name, _MISSING)))
        setattr(cls, name, value)

    def __enter__(self) -> "_Patch":
        return self

    def __exit__(self, *exc) -> None:
        for cls, name, old in reversed(self._saved):
            if old is _MISSING:
                delattr(cls, name)
            else:
                setattr(cls, name, old)


_MISSING = object()


def _timed(original, ns: dict, key: str):
    clock = time.perf_counter_ns
    ns.setdefault(key, 0)

    def timed(self_, *args):
        t0 = clock()
        try:
            return original(self_, *args)
        finally:
            ns[key] += clock() - t0

    return timed


def _slave_classes():
    """The CableCar and BuildingSway classes the FMUs loaded (bundled package bsfmu_*)."""
    found = {}
    for name, module in list(sys.modules.items()):
        if name.startswith("bsfmu_") and name.endswith(".cable_car_slave"):
            found["car"] = module.CableCar
        elif name.startswith("bsfmu_") and name.endswith(".building_sway_slave"):
            found["building"] = module.BuildingSway
    return found


def _best_run(master, repeats: int):
    """Fastest of ``repeats`` runs (the machine is shared: the minimum is the least
    disturbed measurement) and its result."""
    times, res = [], None
    for _ in range(repeats):
        res = master.run()
        if not res.success:
            raise RuntimeError(res.message)
        times.append(res.elapsed)
    return min(times), res


def _best_timed_run(master, repeats: int, accumulators: dict):
    """The fastest of ``repeats`` runs and a copy of the accumulators after it alone."""
    best, best_acc = None, None
    for _ in range(repeats):
        for key in accumulators:
            accumulators[key] = 0
        res = master.run()
        if best is None or res.elapsed < best.elapsed:
            best, best_acc = res, dict(accumulators)
    return best, best_acc


def bench_standard(ssp: Path, t_end: float, repeats: int) -> dict:
    """Total per macro step; the FMI layer measured directly with the models' ``_advance``
    replaced by a no-op (same FMUs, calls, variables and checks, no model work); the model's
    work as the difference, cross-checked by timing ``_advance`` in a normal run."""
    from building_sway.cosim.master import Master, MasterConfig
    from building_sway.cosim.system import load_system

    cfg = MasterConfig(step=H, t_end=t_end, record=RECORD, progress=False)
    n = cfg.n_steps
    per = 1e6 / n
    with load_system(ssp) as system, Master(system, cfg) as master:
        total, res = _best_run(master, repeats)
        classes = _slave_classes()
        with _Patch() as patch:
            advance_ns: dict[str, int] = {}
            for key, cls in classes.items():
                patch.set(cls, "_advance", _timed(cls._advance, advance_ns, key))
            timed_run, advance_ns = _best_timed_run(master, repeats, advance_ns)
        with _Patch() as patch:
            for cls in classes.values():
                patch.set(cls, "_advance", lambda self, t, h: None)
            cheap = max(3 * repeats, 15)  # runs without model work are short: repeat more
            layer, _ = _best_run(master, cheap)
            python_ns: dict[str, int] = {}
            for key, cls in classes.items():
                for method in ("do_step", "get_real", "set_real"):
                    patch.set(cls, method, _timed(getattr(cls, method), python_ns,
                                                  f"{key}.{method}"))
            split_run, python_ns = _best_timed_run(master, cheap, python_ns)
            floor = min(_call_floor(system, n) for _ in range(cheap))
    fmi_us = layer * per
    slave_python_us = sum(python_ns.values()) * 1e-9 * per
    return dict(
        macro_steps=n, seconds=total, per_macro_step_us=total * per,
        fmi_layer_us=fmi_us, model_us=total * per - fmi_us,
        model_us_timed=dict({k: v * 1e-9 * per for k, v in advance_ns.items()},
                            run_total_us=timed_run.elapsed * per),
        fmi_layer_split_us=dict(
            calls_alone=floor * per,
            master_overhead=fmi_us - floor * per,
            slave_python=slave_python_us,
            master_fmpy_pythonfmu_cpp=split_run.elapsed * per - slave_python_us,
            by_method={k: v * 1e-9 * per for k, v in python_ns.items()}),
        target_fmi_layer_us=TARGET_US, meets_target=fmi_us <= TARGET_US,
        q1_peak_m=float(abs(res.value("car.q1")).max()))


def _call_floor(system, n: int) -> float:
    """Seconds for n macro steps of the bare FMI calls of the standard system through fmpy's
    ctypes functions (building: doStep, getReal 4; car: setReal 4, doStep, getReal 4) in a
    plain loop: what any fmpy-based master pays, without exchange logic or checks."""
    from building_sway.cosim.fmi2 import FMI2Slave as Slave

    slaves = {name: Slave(comp) for name, comp in system.components.items()}
    try:
        for s in slaves.values():
            s.setup(0.0, None)
            s.enter_initialization(0.0)
            s.exit_initialization(0.0)
        bvar, cvar = (system.components[c].variables for c in ("building", "car"))
        sway = ("v0", "v0_dot", "v0_ddot", "v0_dddot")
        b_out = (c_uint * 4)(*[bvar[v].vr for v in sway])
        c_in = (c_uint * 4)(*[cvar[v].vr for v in sway])
        c_out = (c_uint * 4)(*[cvar[v.split(".")[1]].vr for v in RECORD])
        u, y = (c_double * 4)(), (c_double * 4)()
        b, c = slaves["building"], slaves["car"]
        bd, bg, bh = b._do_step, b._get_float, b.handle
        cs, cd, cg, ch = c._set_float, c._do_step, c._get_float, c.handle
        t0 = time.perf_counter()
        for k in range(n):
            t = k * H
            bg(bh, b_out, 4, u)
            cs(ch, c_in, 4, u)
            bd(bh, t, H, 1)
            cd(ch, t, H, 1)
            cg(ch, c_out, 4, y)
        return time.perf_counter() - t0
    finally:
        for s in slaves.values():
            s.free()


def bench_in_process(t_end: float, repeats: int) -> dict:
    import numpy as np

    from building_sway.deterministic import solve_deterministic
    from building_sway.params import Parameters

    grid = np.arange(round(t_end / H) + 1) * H
    solve_deterministic(Parameters(), t_end=1.0)  # compile / load the kernel
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = solve_deterministic(Parameters(), times=grid)
        times.append(time.perf_counter() - t0)
    return dict(seconds=min(times), per_output_step_us=min(times) / (grid.size - 1) * 1e6,
                n_rhs=res.n_rhs, success=res.success)


def bench_calls(fmus: dict, n: int = 100_000) -> dict:
    """Per-call cost of fmpy's ctypes fmi2DoStep / fmi2GetReal / fmi2SetReal (1 value)."""
    from building_sway.cosim.fmi2 import FMI2Slave as Slave
    from building_sway.cosim.system import load_system
    from building_sway.testing.linear_pair import LinearPair, write_pair_system

    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, fmu in fmus.items():
            path = write_pair_system(Path(tmp) / f"{name}.ssp", fmu, LinearPair(1, 0.5, 2, -1))
            with load_system(path) as system:
                s = Slave(system.components["lag1"])
                s.setup(0.0, None)
                s.enter_initialization(0.0)
                s.exit_initialization(0.0)
                var = system.components["lag1"].variables
                vr_u, vr_y = (c_uint * 1)(var["u"].vr), (c_uint * 1)(var["y"].vr)
                buf = (c_double * 1)()
                ds, gr, sr, hd = s._do_step, s._get_float, s._set_float, s.handle
                best = [float("inf")] * 3
                for rep in range(3):
                    t0 = time.perf_counter()
                    for k in range(n):
                        ds(hd, (rep * n + k) * 1e-3, 1e-3, 1)
                    t1 = time.perf_counter()
                    for _ in range(n):
                        gr(hd, vr_y, 1, buf)
                    t2 = time.perf_counter()
                    for _ in range(n):
                        sr(hd, vr_u, 1, buf)
                    t3 = time.perf_counter()
                    best = [min(b, x) for b, x in zip(best, (t1 - t0, t2 - t1, t3 - t2))]
                s.free()
            out[name] = dict(do_step_us=best[0] / n * 1e6, get_real_us=best[1] / n * 1e6,
                             set_real_us=best[2] / n * 1e6)
    return out


def bench_trivial_pairs(fmus: dict, n_steps: int, repeats: int, libcosim: bool) -> dict:
    """The master (and libcosim) on a pair of trivial FMUs: pure FMI-layer cost per step."""
    from building_sway.testing.linear_pair import LinearPair, write_pair_system
    from building_sway.cosim.master import Master, MasterConfig
    from building_sway.cosim.system import load_system

    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, fmu in fmus.items():
            path = write_pair_system(Path(tmp) / f"{name}.ssp", fmu,
                                     LinearPair(1.0, 0.5, 2.0, -1.5), x0=(1.0, 0.0))
            # the two Real outputs (what the master recorded before it recorded every type);
            # then every output (the probe's Integer step counters too, through the typed
            # path)
            cfg = MasterConfig(step=1e-3, t_end=n_steps * 1e-3, progress=False,
                               record=("lag1.y", "lag2.y"))
            every = MasterConfig(step=1e-3, t_end=n_steps * 1e-3, progress=False)
            with load_system(path) as system:
                with Master(system, cfg) as master:
                    total, _ = _best_run(master, repeats)
                with Master(system, every) as master:
                    total_every, _ = _best_run(master, repeats)
            entry = dict(master_per_macro_step_us=total / n_steps * 1e6,
                         master_every_output_per_macro_step_us=total_every / n_steps * 1e6)
            if libcosim:
                entry["libcosim_per_step_us"] = min(_libcosim_seconds(path, 1e-3, n_steps)
                                                    for _ in range(repeats)) / n_steps * 1e6
            out[name] = entry
    return out


def _libcosim_seconds(ssp: Path, step: float, n_steps: int) -> float:
    """libcosim's fixed-step loop on an SSP (execution.step(n) in C++, no observer)."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_ssp_file(str(ssp), step_size=round(step * 1e9))
    t0 = time.perf_counter()
    if not execution.step(n_steps):
        raise RuntimeError("libcosim step failed")
    return time.perf_counter() - t0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--t-end", type=float, default=60.0)
    parser.add_argument("--no-libcosim", action="store_true")
    args = parser.parse_args(argv)
    if not args.no_libcosim:
        try:
            import libcosimpy  # noqa: F401
        except ImportError:
            args.no_libcosim = True

    from building_sway.testing.probe_fmus import build_linear_lag_fmu, build_probe_fmu
    from building_sway.cosim.standard import write_standard_system
    from building_sway.fmu import build_fmus

    with tempfile.TemporaryDirectory(prefix="bench_cosim_") as tmp:
        tmp = Path(tmp)
        t0 = time.perf_counter()
        real = build_fmus(tmp / "fmus")
        build_s = time.perf_counter() - t0
        ssp = write_standard_system(tmp / "standard.ssp", fmus=real)
        trivial = {"c_probe": build_probe_fmu(tmp / "probe" / "Probe.fmu"),
                   "pythonfmu_lag": build_linear_lag_fmu(tmp / "lag" / "LinearLag.fmu")}
        result = dict(
            case=dict(system="standard (BuildingSway -> CableCar), harmonic sway",
                      t_end_s=args.t_end, step_s=H, algorithm="jacobi", recorded=list(RECORD)),
            fmu_build_s=build_s,
            in_process=bench_in_process(args.t_end, args.repeats),
            cosim=bench_standard(ssp, args.t_end, args.repeats),
            calls_through_fmpy=bench_calls(trivial),
            trivial_pairs=bench_trivial_pairs(trivial, 20_000, args.repeats,
                                              not args.no_libcosim),
        )
        if not args.no_libcosim:
            n = round(args.t_end / H)
            seconds = min(_libcosim_seconds(ssp, H, n) for _ in range(2))
            result["libcosim_standard"] = dict(seconds=seconds, per_macro_step_us=seconds / n * 1e6)
    result["cosim"]["vs_in_process"] = result["cosim"]["seconds"] / result["in_process"]["seconds"]
    result["machine"] = dict(python=platform.python_version(), cpus=os.cpu_count(),
                             platform=platform.platform())
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
