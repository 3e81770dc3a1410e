"""Shared pieces of the benchmark scripts.

Import it before numpy: it sets ``OPENBLAS_NUM_THREADS=1`` (no spinning BLAS threads taking
a core from the timed code) and puts the checkout on ``sys.path`` (the scripts run from a
checkout without installing).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable

os.environ["OPENBLAS_NUM_THREADS"] = "1"
ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

_FIRST_CALL_SNIPPET = """
import time
t0 = time.perf_counter()
import {module} as m
t1 = time.perf_counter()
r = m.{call}
t2 = time.perf_counter()
print(t1 - t0, t2 - t1, int(r.success))
"""


def fresh_process_first_call(snippet: str) -> tuple[float, float]:
    """Run ``snippet`` in a new Python process (one BLAS thread, the checkout on the path);
    its last line of output is ``import_seconds first_call_seconds ...``: return those two
    numbers (anything printed before it, e.g. a warning, is ignored)."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    out = subprocess.run([sys.executable, "-c", snippet], capture_output=True, text=True,
                         env=env, check=True).stdout.splitlines()[-1].split()
    return float(out[0]), float(out[1])


def first_call_in_fresh_process(module: str, call: str) -> tuple[float, float]:
    """(import seconds, first-call seconds) of ``import module`` and ``module.call`` (an
    expression returning an object with ``success``) in a new process: with numba's disk
    cache in place, the cost of loading it."""
    return fresh_process_first_call(_FIRST_CALL_SNIPPET.format(module=module, call=call))


def time_calls(fn: Callable[[], object], repeats: int
               ) -> tuple[list[float], list[float], object]:
    """(wall seconds, process-CPU seconds, last result) of ``repeats`` calls of ``fn`` (at
    least one)."""
    walls, cpus, result = [], [], None
    for _ in range(max(1, repeats)):
        w0, c0 = time.perf_counter(), time.process_time()
        result = fn()
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
    return walls, cpus, result


def timed_import(*modules: str) -> tuple[float, list]:
    """(seconds, the modules) of importing ``modules`` (dotted names) in this process."""
    import importlib

    t0 = time.perf_counter()
    mods = [importlib.import_module(name) for name in modules]
    return time.perf_counter() - t0, mods


def cold_and_warm(fn: Callable[[], object], repeats: int, *, dispatcher, module: str,
                  call: str) -> tuple[dict, object]:
    """The timings every moment benchmark reports, and the last result of ``fn``.

    ``first_call_s``: the first call of ``fn`` in this process, ``cache_was_warm``: whether it
    loaded the compiled ``dispatcher`` from numba's disk cache (else it compiled);
    ``second_process_import_s`` / ``second_process_first_call_s``: ``import module`` and
    ``module.call`` in a fresh process (the cache exists by then); ``median_s``, ``min_s``,
    ``median_cpu_s`` over ``repeats`` warm calls.
    """
    from statistics import median

    t0 = time.perf_counter()
    fn()
    first = time.perf_counter() - t0
    stats = getattr(dispatcher, "stats", None)
    warm = None if stats is None else bool(sum(stats.cache_hits.values()))
    fresh_import, fresh_first = first_call_in_fresh_process(module, call)
    walls, cpus, result = time_calls(fn, repeats)
    return dict(first_call_s=first, cache_was_warm=warm, second_process_import_s=fresh_import,
                second_process_first_call_s=fresh_first, repeats=len(walls),
                median_s=median(walls), min_s=min(walls), median_cpu_s=median(cpus)), result
