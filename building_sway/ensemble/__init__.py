"""Scale-out of ensembles and sweeps: execution back-ends (in-process threads, a local Dask
cluster, a remote Dask scheduler; :mod:`.backends`), the chunk driver with progress and
chunk plans (:mod:`.chunking`), resumable result directories (:mod:`.resultstore`), the
chunked Monte Carlo and co-simulation ensembles (:mod:`.runs`) and design sweeps over
parameter grids (:mod:`.sweep`).

Results never depend on the back-end, the number of workers or the chunking. A new
back-end subclasses :class:`Backend` (``imap``, ``n_workers``, ``describe``, ``close``) and
is chosen in :func:`make_backend`.
"""

from .backends import Backend, DaskBackend, InProcessBackend, make_backend
from .chunking import ChunkedRun, Progress, run_chunked
from .runs import EnsembleRun, cosim_ensemble, montecarlo_ensemble
from .sweep import SweepAxis, SweepResult, parse_axis, run_sweep

__all__ = ["Backend", "InProcessBackend", "DaskBackend", "make_backend", "ChunkedRun",
           "Progress", "run_chunked", "EnsembleRun", "montecarlo_ensemble", "cosim_ensemble",
           "SweepAxis", "SweepResult", "parse_axis", "run_sweep"]
