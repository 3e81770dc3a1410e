"""Resumable, loss-free result directories for chunked runs (Monte Carlo ensembles, sweeps).

Layout of a results directory::

    DIR/manifest.json          what the run is, and the status of every chunk
    DIR/chunks/chunk-000012.npz  one file per finished chunk (numpy .npz, no pickles)

The manifest holds the run's *identity* (kind, parameters, seeds, sample count, settings),
the code version that computed it (package version and a SHA-256 of the numerical modules),
the chunk plan, and per chunk its status and the SHA-256 of its file. Every file is written
atomically (temporary file, fsync, rename: :func:`building_sway.results.atomic_write_bytes`),
the chunk file before the manifest entry that declares it done, so a run killed at any
instant (Ctrl-C, a killed client) leaves a consistent directory: at worst a finished chunk
whose manifest entry was not yet written, which is computed again.

Resuming (:meth:`ResultStore.open_run` with ``resume=True``) refuses a directory of a
different run, naming every field that differs, and checks each stored chunk's checksum: a
missing file is recomputed (with a message), a corrupt one is refused (or recomputed when
asked to).
"""

from __future__ import annotations

import datetime
import hashlib
import io
import json
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..errors import ResultStoreError
from ..results import atomic_write_bytes, atomic_write_text

__all__ = ["FORMAT", "MANIFEST", "ResultStoreError", "code_version", "ResultStore",
           "encode_arrays", "decode_arrays", "encode_chunk_result", "decode_chunk_result",
           "encode_cosim_chunk", "decode_cosim_chunk"]

FORMAT = 1  # layout version of the directory and of the chunk files
MANIFEST = "manifest.json"
#: Parts of ``building_sway/`` that do not change the numbers of a run (input/output, CLI,
#: back-ends, co-simulation and FMU building, test support), as paths relative to the
#: package; every other ``building_sway/**/*.py`` is hashed into the code version.
NON_NUMERICAL = ("__init__.py", "errors.py", "results.py", "validation.py", "jit.py",
                 "ensemble/__init__.py", "ensemble/resultstore.py", "ensemble/runs.py",
                 "ensemble/backends.py", "ensemble/chunking.py", "cli", "cosim", "fmu",
                 "testing")


def code_version() -> dict[str, str]:
    """``{"version": package version, "source_sha256": SHA-256 of the numerical modules}``
    (every ``building_sway/**/*.py`` but :data:`NON_NUMERICAL`). Any edit of them, even of
    a comment, makes a stored run another run's: resuming is refused."""
    from .. import __version__

    package = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for path in sorted(package.rglob("*.py")):
        rel = path.relative_to(package).as_posix()
        if rel in NON_NUMERICAL or rel.split("/")[0] in NON_NUMERICAL:
            continue
        h.update(rel.encode() + b"\0" + path.read_bytes() + b"\0")
    return {"version": __version__, "source_sha256": h.hexdigest()}


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def _flatten(obj: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(obj, Mapping):
        out: dict[str, Any] = {}
        for k, v in obj.items():
            out.update(_flatten(v, f"{prefix}{k}."))
        return out
    return {prefix[:-1]: obj}


def _differences(stored: Mapping, wanted: Mapping) -> list[str]:
    a, b = _flatten(stored), _flatten(wanted)
    out = []
    for key in sorted(set(a) | set(b)):
        if a.get(key, "<absent>") != b.get(key, "<absent>"):
            out.append(f"{key} = {a.get(key, '<absent>')!r} in the directory, "
                       f"{b.get(key, '<absent>')!r} in this run")
    return out


def _normalise(obj: Any) -> Any:
    """JSON round trip (tuples -> lists, numpy scalars -> Python), for exact comparison."""
    return json.loads(json.dumps(obj, default=lambda o: o.item() if hasattr(o, "item")
                                 else list(o)))


class ResultStore:
    """A results directory of one chunked run; create or resume it with :meth:`open_run`.

    Attributes
    ----------
    path : Path
    chunks : list
        The chunk plan (as stored: JSON values, e.g. ``[start, stop]`` block ranges).
    messages : list of str
        What was found on opening (missing or recomputed chunks), for the user.
    """

    def __init__(self, path: Path, manifest: dict, done: set[int], messages: list[str]):
        self.path = path
        self._manifest = manifest
        self._done = done
        self.messages = messages

    # --- opening ---------------------------------------------------------------------------
    @classmethod
    def open_run(cls, path, *, identity: Mapping[str, Any], chunks: Sequence, resume: bool,
                 recompute_corrupt: bool = False) -> "ResultStore":
        """Create a new results directory (``resume=False``) or continue one (``True``).

        Parameters
        ----------
        path : path-like
        identity : mapping
            JSON-serialisable description of what fixes the run's numbers.
        chunks : sequence
            The chunk plan of a new run (JSON-serialisable per chunk). On resume the stored
            plan is kept.
        resume : bool
        recompute_corrupt : bool
            On resume, recompute a chunk whose file fails its checksum instead of refusing.

        Raises
        ------
        ResultStoreError
            New run: the folder already holds a run or other files. Resume: no manifest, a
            different run (the message lists every differing field, the code version
            included), or a corrupt chunk file (unless ``recompute_corrupt``).
        """
        path = Path(path)
        identity = _normalise(dict(identity))
        code = code_version()
        manifest_path = path / MANIFEST
        if not resume:
            if manifest_path.exists():
                raise ResultStoreError(f"{path} already holds a run ({MANIFEST}); continue it "
                                       f"with --resume {path}, or choose a new folder")
            if path.exists() and any(path.iterdir()):
                raise ResultStoreError(f"{path} is not empty and not a results directory; "
                                       "choose a new or empty folder")
            manifest = {"format": FORMAT, "created": _now(), "code": code,
                        "identity": identity, "chunks": _normalise(list(chunks)),
                        "status": {}, "complete": False}
            store = cls(path, manifest, set(), [])
            store._write_manifest()
            return store
        if not manifest_path.exists():
            raise ResultStoreError(f"{path} is not a results directory (no {MANIFEST})")
        try:
            manifest = json.loads(manifest_path.read_text())
            stored = {"format": manifest["format"], "code": manifest["code"],
                      "identity": manifest["identity"]}
            manifest["chunks"], manifest["status"]
        except (json.JSONDecodeError, KeyError, TypeError, UnicodeDecodeError) as exc:
            raise ResultStoreError(f"{manifest_path} is corrupt ({type(exc).__name__}: "
                                   f"{exc})") from None
        diff = _differences(stored, {"format": FORMAT, "code": code, "identity": identity})
        if diff:
            raise ResultStoreError(f"{path} holds a different run; mismatch: "
                                   + "; ".join(diff))
        store = cls(path, manifest, set(), [])
        store._verify(recompute_corrupt)
        return store

    def _verify(self, recompute_corrupt: bool) -> None:
        n = len(self._manifest["chunks"])
        for key, entry in sorted(self._manifest["status"].items(), key=lambda kv: int(kv[0])):
            i = int(key)
            if not 0 <= i < n or entry.get("status") != "done":
                continue
            file = self.path / entry["file"]
            if not file.exists():
                self.messages.append(f"chunk {i}: {entry['file']} is missing; recomputing it")
                continue
            digest = hashlib.sha256(file.read_bytes()).hexdigest()
            if digest != entry["sha256"]:
                text = (f"chunk {i}: {entry['file']} is corrupt (SHA-256 {digest[:16]}... on "
                        f"disk, {entry['sha256'][:16]}... in {MANIFEST})")
                if not recompute_corrupt:
                    raise ResultStoreError(f"{self.path}: {text}; rerun with "
                                           "--recompute-corrupt to compute it again")
                self.messages.append(text + "; recomputing it")
                continue
            self._done.add(i)

    # --- access ----------------------------------------------------------------------------
    @property
    def chunks(self) -> list:
        return list(self._manifest["chunks"])

    @property
    def identity(self) -> dict:
        return dict(self._manifest["identity"])

    def completed(self) -> set[int]:
        """Indices of the chunks stored and verified."""
        return set(self._done)

    def _file(self, i: int) -> str:
        return f"chunks/chunk-{i:06d}.npz"

    def load(self, i: int) -> bytes:
        """The bytes of stored chunk ``i`` (checksum verified again)."""
        entry = self._manifest["status"][str(i)]
        data = (self.path / entry["file"]).read_bytes()
        if hashlib.sha256(data).hexdigest() != entry["sha256"]:
            raise ResultStoreError(f"{self.path}: chunk {i}: {entry['file']} changed on disk "
                                   "since it was verified (checksum mismatch)")
        return data

    def save(self, i: int, data: bytes) -> None:
        """Store chunk ``i``: the file atomically, then its manifest entry."""
        i = int(i)
        if not 0 <= i < len(self._manifest["chunks"]):
            raise ValueError(f"chunk {i} is not in the plan of {len(self._manifest['chunks'])}")
        name = self._file(i)
        atomic_write_bytes(self.path / name, data)
        self._manifest["status"][str(i)] = {"status": "done", "file": name,
                                           "sha256": hashlib.sha256(data).hexdigest(),
                                           "bytes": len(data), "finished": _now()}
        self._done.add(i)
        self._write_manifest()

    def finish(self) -> None:
        """Mark the run complete (all chunks stored)."""
        if len(self._done) == len(self._manifest["chunks"]):
            self._manifest["complete"] = True
            self._write_manifest()

    def _write_manifest(self) -> None:
        n = len(self._manifest["chunks"])
        self._manifest["n_chunks"] = n
        self._manifest["n_done"] = len(self._done)
        atomic_write_text(self.path / MANIFEST, json.dumps(self._manifest, indent=1) + "\n")


# --- codecs -----------------------------------------------------------------------------------
def encode_arrays(arrays: Mapping[str, Any]) -> bytes:
    """``{name: array}`` as the bytes of an uncompressed ``.npz`` (exact float64)."""
    buf = io.BytesIO()
    np.savez(buf, **{k: np.asarray(v) for k, v in arrays.items()})
    return buf.getvalue()


def decode_arrays(data: bytes) -> dict[str, np.ndarray]:
    """Inverse of :func:`encode_arrays` (no pickles allowed)."""
    with np.load(io.BytesIO(data), allow_pickle=False) as npz:
        return {k: npz[k] for k in npz.files}


def encode_chunk_result(result) -> bytes:
    """A :class:`~building_sway.montecarlo.engine.ChunkResult` as ``.npz`` bytes, bit-exact.

    Each node of its :class:`~building_sway.montecarlo.stats.PairwiseReduction` (level, index, count,
    mean, M2, M3, M4) is stored as it is, so the decoded chunk merges to the same bits.
    """
    arrays: dict[str, Any] = {
        "n_diverged": np.int64(result.n_diverged),
        "first_divergence": np.array(result.first_divergence or (-1, -1), dtype=np.int64)}
    for j, ((level, index), node) in enumerate(result.moments.nodes()):
        m2, m3, m4 = node.central_sums
        arrays[f"node{j}_key"] = np.array([level, index, node.count], dtype=np.int64)
        arrays[f"node{j}_mean"] = node.mean
        arrays[f"node{j}_m2"], arrays[f"node{j}_m3"], arrays[f"node{j}_m4"] = m2, m3, m4
    return encode_arrays(arrays)


def decode_chunk_result(data: bytes):
    """Inverse of :func:`encode_chunk_result`."""
    from ..montecarlo.engine import ChunkResult
    from ..montecarlo.stats import PairwiseReduction, RunningMoments

    arrays = decode_arrays(data)
    nodes = []
    j = 0
    while f"node{j}_key" in arrays:
        level, index, count = (int(v) for v in arrays[f"node{j}_key"])
        nodes.append(((level, index), RunningMoments.from_arrays(
            count, arrays[f"node{j}_mean"], arrays[f"node{j}_m2"], arrays[f"node{j}_m3"],
            arrays[f"node{j}_m4"])))
        j += 1
    red = PairwiseReduction.from_nodes(nodes)
    first = tuple(int(v) for v in arrays["first_divergence"])
    return ChunkResult(red, int(arrays["n_diverged"]), None if first == (-1, -1) else first)


def encode_cosim_chunk(items) -> bytes:
    """The output of ``cosim.ensemble.run_blocks`` (``[(block, RunningMoments, n_failed,
    first_failure (t, sample, message) or None)]``) as ``.npz`` bytes, bit-exact."""
    arrays = {}
    for j, (k, moments, n_failed, failure) in enumerate(items):
        m2, m3, m4 = moments.central_sums
        arrays[f"b{j}_key"] = np.array([k, moments.count, n_failed], dtype=np.int64)
        arrays[f"b{j}_mean"], arrays[f"b{j}_m2"] = moments.mean, m2
        arrays[f"b{j}_m3"], arrays[f"b{j}_m4"] = m3, m4
        if failure is not None:
            arrays[f"b{j}_fail_t"] = np.float64(failure[0])
            arrays[f"b{j}_fail_i"] = np.int64(failure[1])
            arrays[f"b{j}_fail_msg"] = np.array(str(failure[2]))
    return encode_arrays(arrays)


def decode_cosim_chunk(data: bytes) -> list:
    """Inverse of :func:`encode_cosim_chunk`."""
    from ..montecarlo.stats import RunningMoments

    a = decode_arrays(data)
    out, j = [], 0
    while f"b{j}_key" in a:
        k, count, n_failed = (int(v) for v in a[f"b{j}_key"])
        moments = RunningMoments.from_arrays(count, a[f"b{j}_mean"], a[f"b{j}_m2"],
                                             a[f"b{j}_m3"], a[f"b{j}_m4"])
        failure = None
        if f"b{j}_fail_t" in a:
            failure = (float(a[f"b{j}_fail_t"]), int(a[f"b{j}_fail_i"]),
                       str(a[f"b{j}_fail_msg"]))
        out.append((k, moments, n_failed, failure))
        j += 1
    return out
