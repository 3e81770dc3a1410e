"""Execution back-ends and resumable result directories (building_sway.ensemble.runs, .resultstore).

Every comparison of statistics is exact (``np.array_equal``): the chunk seeds come from the
blocks' ``SeedSequence(seed, spawn_key=(k,))`` and the statistics merge over a fixed binary
tree, so the back-end, the number of workers, the chunking, a killed worker and a resumed
interruption must not change a single bit. One local Dask cluster of 2 worker processes is
shared by the module.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from io import StringIO
from pathlib import Path

import numpy as np
import pytest

from building_sway.montecarlo import engine as mc
from building_sway.ensemble import runs as parallel
from building_sway.errors import ParameterError
from building_sway.params import Parameters
from building_sway.results import read_csv
from building_sway.ensemble.resultstore import (
    MANIFEST, ResultStoreError, decode_chunk_result, encode_chunk_result,
)

ROOT = Path(__file__).resolve().parents[1]
P0 = Parameters()
ST = mc.MonteCarloSettings(output_every=7)  # paper's case, 0-60 s, statistics every 0.25 s
N = 8192  # 128 blocks of 64
BPC = 16  # blocks per chunk: 8 chunks of 1024 samples


def _assert_identical(a, b):
    for name in ("means", "variances", "se_means", "se_variances"):
        x, y = getattr(a, name), getattr(b, name)
        assert np.array_equal(x, y), f"{name} differs: max |diff| = {np.max(np.abs(x - y)):.3g}"
    assert a.n_samples == b.n_samples and a.success and b.success


@pytest.fixture(scope="module")
def dask_backend():
    backend = parallel.DaskBackend.local(2)  # LocalCluster(2 workers, 1 thread, processes)
    try:
        # warm up: every worker loads the compiled kernels once
        parallel.montecarlo_ensemble(P0, n_samples=256, seed=0, settings=ST, backend=backend,
                                     blocks_per_chunk=1)
        yield backend
    finally:
        backend.close()


@pytest.fixture(scope="module")
def reference():
    """The in-process engine's own statistics (its thread pool, no chunks)."""
    return mc.run_montecarlo(P0, n_samples=N, seed=7, dt_output=7 * ST.dt, progress=False)


@pytest.fixture
def cli_main():
    """``building_sway.cli`` (which registers this module's commands)."""
    from building_sway.cli import main

    return main


def _ensemble(**kw):
    kw = {"n_samples": N, "seed": 7, "settings": ST, "blocks_per_chunk": BPC, **kw}
    return parallel.montecarlo_ensemble(P0, **kw)


# --- identical results whatever the back-end ----------------------------------------------
@pytest.mark.slow
def test_dask_and_threads_are_bit_identical_to_the_engine(dask_backend, reference):
    _assert_identical(_ensemble(backend=dask_backend).statistics, reference)
    _assert_identical(_ensemble(backend=dask_backend, blocks_per_chunk=5).statistics,
                      reference)
    _assert_identical(_ensemble(backend=parallel.InProcessBackend(2),
                                blocks_per_chunk=3).statistics, reference)


def test_existing_scheduler_by_address(dask_backend, reference):
    address = dask_backend.client.scheduler.address
    with parallel.DaskBackend.connect(address, timeout=5.0) as remote:
        assert remote.n_workers == 2
        _assert_identical(_ensemble(backend=remote).statistics, reference)


@pytest.mark.slow
def test_killed_worker_gives_identical_results(dask_backend, reference):
    before = dask_backend.worker_pids()
    victim = sorted(before.values())[0]
    killed = []

    def kill_after_first(done, total):
        if done == 1 and not killed:
            os.kill(victim, signal.SIGKILL)  # mid-run: both workers hold a chunk
            killed.append(victim)

    out = _ensemble(backend=dask_backend, progress=kill_after_first)
    assert killed and out.run.n_chunks == N // 64 // BPC
    _assert_identical(out.statistics, reference)
    dask_backend.client.wait_for_workers(2, timeout=60)  # the nanny restarts the worker
    assert victim not in dask_backend.worker_pids().values()


# --- resuming -------------------------------------------------------------------------------
class _Stop(Exception):
    """Raised by the progress hook to interrupt a run (as Ctrl-C would)."""


def _stop_after(k):
    def hook(done, total):
        if done == k:
            raise _Stop

    return hook


@pytest.mark.slow
def test_interrupted_dask_run_resumes_computing_only_missing_chunks(dask_backend, reference,
                                                                     tmp_path):
    folder = tmp_path / "run"
    with pytest.raises(_Stop):
        _ensemble(backend=dask_backend, results=folder, progress=_stop_after(3))
    manifest = json.loads((folder / MANIFEST).read_text())
    assert manifest["n_done"] == 3 and not manifest["complete"]
    out = _ensemble(backend=dask_backend, results=folder, resume=True)
    assert len(out.run.reused) == 3 and len(out.run.computed) == 8 - 3
    assert set(out.run.reused).isdisjoint(out.run.computed)
    _assert_identical(out.statistics, reference)
    assert json.loads((folder / MANIFEST).read_text())["complete"]
    again = _ensemble(results=folder, resume=True)  # complete: nothing to compute
    assert again.run.computed == () and len(again.run.reused) == 8
    _assert_identical(again.statistics, reference)


@pytest.mark.slow
def test_deleted_chunk_files_are_recomputed(tmp_path, reference):
    folder = tmp_path / "run"
    _ensemble(backend=parallel.InProcessBackend(2), results=folder)
    for i in (2, 5):
        (folder / "chunks" / f"chunk-{i:06d}.npz").unlink()
    out = _ensemble(results=folder, resume=True)
    assert sorted(out.run.computed) == [2, 5] and len(out.run.reused) == 6
    assert any("chunk 2" in m and "missing" in m for m in out.messages)
    _assert_identical(out.statistics, reference)




@pytest.mark.slow
def test_killed_client_resumes_identically(tmp_path, cli_main, capsys):
    """SIGKILL the client process (the ``montecarlo`` command) mid-run, then resume."""
    folder, csv = tmp_path / "run", tmp_path / "mc.csv"
    args = ["montecarlo", "--samples", "12800", "--seed", "3", "--dt-output", "0.25",
            "--blocks-per-chunk", "8", "--progress", "off", "--output", str(csv)]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get(
        "PYTHONPATH", "")]), OPENBLAS_NUM_THREADS="1")
    proc = subprocess.Popen([sys.executable, "-m", "building_sway.cli", *args, "--threads", "1",
                             "--results", str(folder)], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    n_done, deadline = 0, time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            n_done = json.loads((folder / MANIFEST).read_text())["n_done"]
        except (FileNotFoundError, json.JSONDecodeError, KeyError):
            n_done = 0
        if n_done >= 3:
            break
        time.sleep(0.01)
    proc.kill()
    proc.wait()
    assert 3 <= n_done < 25, f"the client was not killed mid-run ({n_done} of 25 chunks)"
    n_done = json.loads((folder / MANIFEST).read_text())["n_done"]
    assert cli_main(args + ["--resume", str(folder)]) == 0
    out = capsys.readouterr().out
    assert f"{25 - n_done} of 25 chunks computed, {n_done} reused" in out
    ref = mc.run_montecarlo(P0, n_samples=12800, seed=3, dt_output=7 * ST.dt, progress=False)
    cols = read_csv(csv)
    assert np.array_equal(cols["var_q1"], ref.variances[:, 0])
    assert np.array_equal(cols["se_var_uM"], ref.se_variances[:, ref.index("uM")])


# --- refusing wrong directories -------------------------------------------------------------
def test_mismatched_directory_is_refused_naming_the_fields(tmp_path):
    folder = tmp_path / "run"
    small = dict(n_samples=128, settings=mc.MonteCarloSettings(t_end=1.0), blocks_per_chunk=1)
    _ensemble(results=folder, **small)
    with pytest.raises(ResultStoreError, match="already holds a run"):
        _ensemble(results=folder, **small)
    with pytest.raises(ResultStoreError) as err:
        parallel.montecarlo_ensemble(P0.replace(V=3.0), seed=8, results=folder, resume=True,
                                     **small)
    msg = str(err.value)
    assert "travel_speed = 3.5 in the directory, 3.0 in this run" in msg
    assert "seed = 7 in the directory, 8 in this run" in msg
    manifest = json.loads((folder / MANIFEST).read_text())
    manifest["code"]["source_sha256"] = "0" * 64  # written by other numerical code
    (folder / MANIFEST).write_text(json.dumps(manifest))
    with pytest.raises(ResultStoreError, match=r"code\.source_sha256 = '0000"):
        _ensemble(results=folder, resume=True, **small)
    with pytest.raises(ResultStoreError, match="not a results directory"):
        _ensemble(results=tmp_path / "empty", resume=True, **small)
    (folder / MANIFEST).write_text("{ truncated")
    with pytest.raises(ResultStoreError, match="corrupt"):
        _ensemble(results=folder, resume=True, **small)


def test_corrupt_chunk_is_refused_or_recomputed(tmp_path):
    folder = tmp_path / "run"
    small = dict(n_samples=192, settings=mc.MonteCarloSettings(t_end=1.0), blocks_per_chunk=1)
    first = _ensemble(results=folder, **small)
    chunk = folder / "chunks" / "chunk-000001.npz"
    data = bytearray(chunk.read_bytes())
    data[len(data) // 2] ^= 0xFF
    chunk.write_bytes(bytes(data))
    with pytest.raises(ResultStoreError, match=r"chunk 1: chunks/chunk-000001\.npz is corrupt "
                                               r"\(SHA-256 .*--recompute-corrupt"):
        _ensemble(results=folder, resume=True, **small)
    out = _ensemble(results=folder, resume=True, recompute_corrupt=True, **small)
    assert out.run.computed == (1,) and "corrupt" in out.messages[0]
    _assert_identical(out.statistics, first.statistics)


def test_chunk_codec_is_bit_exact_and_keeps_divergence():
    res = mc.run_chunk(P0, [1, 2, 3], seed=4, n_samples=300,
                       settings=mc.MonteCarloSettings(t_end=1.0))
    res.n_diverged, res.first_divergence = 2, (17, 99)
    back = decode_chunk_result(encode_chunk_result(res))
    assert back.n_diverged == 2 and back.first_divergence == (17, 99)
    assert back.moments.block_ranges == res.moments.block_ranges
    a, b = res.moments.result(), back.moments.result()
    assert a.count == b.count and np.array_equal(a.mean, b.mean)
    assert all(np.array_equal(x, y) for x, y in zip(a.central_sums, b.central_sums))


# --- bad input and failures -------------------------------------------------------------------
def _does_not_hang(fn, *, guard: float = 60.0):
    """Run ``fn`` in a thread; fail if it has not returned after ``guard`` seconds (a hang,
    not a speed: the timeouts under test are a few seconds and their messages name them).
    Returns what ``fn`` returned or re-raises what it raised."""
    box = {}

    def target():
        try:
            box["value"] = fn()
        except BaseException as exc:  # noqa: BLE001 - re-raised below
            box["error"] = exc

    worker = threading.Thread(target=target, daemon=True)
    worker.start()
    worker.join(guard)
    assert not worker.is_alive(), f"still running after {guard:g} s: it hangs"
    if "error" in box:
        raise box["error"]
    return box.get("value")


def test_unreachable_scheduler_fails_within_the_timeout():
    with pytest.raises(ConnectionError, match=r"cannot reach the Dask scheduler at "
                                              r"tcp://127\.0\.0\.1:1 within 1 s"):
        _does_not_hang(lambda: parallel.DaskBackend.connect("127.0.0.1:1", timeout=1.0))


def test_a_port_that_is_not_a_scheduler_is_refused_quickly():
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()

    def answer_garbage():
        conn, _ = server.accept()
        conn.sendall(b"HTTP/1.0 400 Bad Request\r\n\r\n" * 8)
        conn.close()

    threading.Thread(target=answer_garbage, daemon=True).start()
    with pytest.raises(ConnectionError):
        _does_not_hang(lambda: parallel.DaskBackend.connect(
            f"tcp://127.0.0.1:{server.getsockname()[1]}", timeout=2.0))
    server.close()


@pytest.mark.parametrize("address", ["", "tcp://host", "tcp://host:0", "host:port",
                                     "http://host:8786"])
def test_malformed_scheduler_address(address):
    with pytest.raises(ParameterError, match="^scheduler = "):
        parallel.make_backend(scheduler=address)


def test_backend_choice_and_chunk_errors():
    with pytest.raises(ParameterError, match="exclude each other"):
        parallel.make_backend(workers=2, scheduler="tcp://127.0.0.1:8786")
    assert isinstance(parallel.make_backend(threads=2), parallel.InProcessBackend)
    with pytest.raises(ParameterError, match="--threads is for the in-process"):
        parallel.make_backend(workers=2, threads=2)
    with pytest.raises(ParameterError, match="^threads = 0 is invalid"):
        parallel.InProcessBackend(0)
    with pytest.raises(ParameterError, match="resume needs a results directory"):
        _ensemble(resume=True)


def test_automatic_chunk_plan():
    plan = parallel.auto_chunk_plan
    assert plan(313, 2) == [(0, 40)] + [(40 + 39 * i, 79 + 39 * i) for i in range(7)]
    assert len(plan(15625, 2)) == 246 and len(plan(313, 1)) == 5  # at most 64 blocks
    assert plan(63, 2) == [(a, a + 9) for a in range(0, 63, 9)][:7]  # 7 chunks of 9 blocks
    assert plan(5, 8) == [(0, 5)]  # a run smaller than one chunk
    for n_blocks in range(1, 2000, 7):
        for workers in range(1, 17):
            chunks = plan(n_blocks, workers)
            sizes = [b - a for a, b in chunks]
            assert chunks[0][0] == 0 and chunks[-1][1] == n_blocks
            assert all(a1 == b0 for (_, b0), (a1, _) in zip(chunks, chunks[1:]))
            assert max(sizes) - min(sizes) <= 1 and max(sizes) <= 64
            assert min(sizes) >= 8 or len(chunks) == 1
            if 8 * 4 * workers <= n_blocks <= 64 * 4 * workers:
                assert len(chunks) == 4 * workers, (n_blocks, workers, len(chunks))
            elif n_blocks > 64 * 4 * workers:  # more chunks, a multiple of the workers
                assert len(chunks) % workers == 0 and max(sizes) <= 64


def test_balanced_ranges():
    assert parallel.balanced_ranges(10, 3) == [(0, 4), (4, 7), (7, 10)]
    assert parallel.balanced_ranges(2, 5) == [(0, 1), (1, 2)]
    assert parallel.balanced_ranges(0, 3) == []
    with pytest.raises(ParameterError, match="chunks = 0 is invalid"):
        parallel.balanced_ranges(4, 0)


def test_default_chunking_on_dask_is_identical(dask_backend, reference):
    out = _ensemble(backend=dask_backend, blocks_per_chunk=None)
    assert out.run.n_chunks == 8  # 128 blocks, 4 chunks per worker: 16 blocks per chunk
    _assert_identical(out.statistics, reference)


@pytest.mark.slow
def test_local_cluster_workers_get_the_quiet_settings(dask_backend):
    import dask

    def settings():
        return {k: dask.config.get(k) for k in parallel.LOCAL_CLUSTER_CONFIG}

    for restart in (False, True):  # the Nannies give them to the workers they restart too
        if restart:
            dask_backend.client.restart()
            dask_backend.client.wait_for_workers(2, timeout=60)
        got = dask_backend.client.run(settings)
        assert len(got) == 2
        for worker, values in got.items():
            assert values == parallel.LOCAL_CLUSTER_CONFIG, (restart, worker)


def test_a_failing_chunk_raises_in_the_client(dask_backend):
    with pytest.raises(ParameterError, match="dt"):  # raised in the worker, re-raised here
        parallel.montecarlo_ensemble(P0, n_samples=64, settings=mc.MonteCarloSettings(dt=0.1),
                                     backend=dask_backend)


def test_progress_log_lines():
    stream = StringIO()
    bar = parallel.Progress(4, mode="log", desc="run", log_every=0.0, stream=stream)
    for k in range(1, 5):
        bar.update(k)
    bar.close()
    lines = stream.getvalue().splitlines()
    assert lines[0].startswith("run: 1/4 chunks done (25 %), ETA ")
    assert lines[-1] == "run: 4/4 chunks done (100 %)"
    quiet = StringIO()
    parallel.Progress(4, mode="log", log_every=1e9, stream=quiet).update(1)
    assert quiet.getvalue() == ""  # only every log_every seconds, and at the end


# --- the command --------------------------------------------------------------------------------
@pytest.mark.slow
def test_montecarlo_command_on_a_scheduler(dask_backend, reference, tmp_path, cli_main, capsys):
    csv, png = tmp_path / "mc.csv", tmp_path / "mc.png"
    code = cli_main(["montecarlo", "--samples", str(N), "--seed", "7", "--dt-output", "0.25",
                     "--scheduler", dask_backend.client.scheduler.address, "--progress", "off",
                     "--output", str(csv), "--plot", str(png)])
    out, err = capsys.readouterr()
    assert code == 0, err
    cols = read_csv(csv)
    labels = ["q1", "q1_dot", "uM", "uM_dot", "v0", "v0_dot", "X"]
    assert list(cols) == ["time"] + [f"{p}_{s}" for s in labels
                                     for p in ("mean", "var", "se_mean", "se_var")]
    for s in labels:
        k = reference.index(s)
        assert np.array_equal(cols[f"mean_{s}"], reference.means[:, k])
        assert np.array_equal(cols[f"se_var_{s}"], reference.se_variances[:, k])
    assert "Dask scheduler" in out and png.stat().st_size > 10_000


@pytest.mark.parametrize("extra, message", [
    (["--seed", "1.5"], "seed = '1.5' is invalid (not an integer)"),
    (["--seed", "-1"], "seed = -1 is invalid"),
    (["--samples", "0"], "samples = 0 is invalid"),
    (["--samples", "-5"], "samples = -5 is invalid"),
    (["--dt", "-0.01"], "dt = -0.01 s is invalid"),
    (["--dt-output", "0"], "dt_output = 0.0 s is invalid"),
    (["--t-end", "abc"], "t_end = 'abc' s is invalid (not a number)"),
    (["--scheduler", "nohost"], "scheduler = 'nohost' is invalid (malformed)"),
    (["--workers", "0"], "workers = 0 is invalid"),
    (["--blocks-per-chunk", "0"], "blocks-per-chunk = 0 is invalid"),
    (["--recompute-corrupt"], "--recompute-corrupt needs --resume DIR"),
    (["--set", "V=fast"], "travel_speed = 'fast' is not a number"),
])
def test_montecarlo_command_bad_input_is_one_line(extra, message, tmp_path, cli_main, capsys):
    code = cli_main(["montecarlo", "--output", str(tmp_path / "x.csv"), *extra])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and message in err, err


def test_montecarlo_command_unreachable_scheduler(tmp_path, cli_main, capsys):
    code = _does_not_hang(lambda: cli_main(["montecarlo", "--scheduler", "tcp://127.0.0.1:1",
                                            "--connect-timeout", "1", "--output",
                                            str(tmp_path / "x.csv")]))
    err = capsys.readouterr().err
    assert code == 1 and "cannot reach the Dask scheduler" in err and err.count("\n") == 1
    assert "within 1 s" in err


# --- ensembles through co-simulation ----------------------------------------------------------
@pytest.mark.fmu
@pytest.mark.slow
def test_cosim_ensemble_on_dask_is_identical_and_resumable(dask_backend, tmp_path):
    ensemble = pytest.importorskip("building_sway.cosim.ensemble")
    pytest.importorskip("pythonfmu")
    from building_sway.cli import Parser
    from building_sway.cli.cosim_commands import add_commands as cosim_commands
    from building_sway.cosim.master import MasterConfig

    parser = Parser(prog="building-sway")
    cosim_commands(parser.add_subparsers(dest="command", parser_class=Parser))
    ssp = tmp_path / "nb.ssp"
    args = parser.parse_args(["system", "--mode", "narrowband", "--seed", "3", "--t-end", "2",
                              "--out", str(ssp)])
    args.func(args)
    cfg = ensemble.EnsembleConfig(master=MasterConfig(step=0.05, t_end=2.0), n_samples=6,
                                  block_size=2, n_workers=1, progress=False)
    ref = ensemble.run_cosim_ensemble(ssp, cfg)
    on_dask = parallel.cosim_ensemble(ssp, cfg, backend=dask_backend, blocks_per_chunk=1)
    _assert_identical(on_dask.statistics, ref)
    assert on_dask.statistics.labels == ref.labels and on_dask.statistics.message == ref.message
    folder = tmp_path / "run"
    parallel.cosim_ensemble(ssp, cfg, results=folder, blocks_per_chunk=1)
    (folder / "chunks" / "chunk-000001.npz").unlink()
    again = parallel.cosim_ensemble(ssp, cfg, results=folder, resume=True)
    assert again.run.computed == (1,) and len(again.run.reused) == 2
    _assert_identical(again.statistics, ref)
    with pytest.raises(ResultStoreError, match=r"identity\.config\.n_samples = 6"):
        parallel.cosim_ensemble(ssp, ensemble.EnsembleConfig(
            master=cfg.master, n_samples=4, block_size=2), results=folder, resume=True)


def test_workers_with_other_code_are_refused(dask_backend, monkeypatch):
    from building_sway.ensemble import resultstore

    real = resultstore.code_version()
    monkeypatch.setattr(resultstore, "code_version",
                        lambda: dict(real, source_sha256="f" * 64))  # this client only
    with pytest.raises(ConnectionError, match=r"2 of 2 workers of .* run other building_sway "
                                              r"code than this client"):
        parallel.DaskBackend.connect(dask_backend.client.scheduler.address, timeout=5.0)


@pytest.mark.slow
def test_a_scheduler_without_workers_is_refused_within_the_timeout():
    from distributed import LocalCluster

    with LocalCluster(n_workers=0, processes=False, protocol="tcp", dashboard_address=":0"
                      ) as empty:
        with pytest.raises(ConnectionError, match=r"has no workers \(none joined within 1 s\)"):
            _does_not_hang(lambda: parallel.DaskBackend.connect(empty.scheduler_address,
                                                                timeout=1.0))
