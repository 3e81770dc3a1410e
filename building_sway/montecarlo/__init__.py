"""Monte Carlo of the non-linear SDE (3.4)-(3.6): the seeded, chunkable ensemble engine
(:mod:`.engine`) and its streaming, mergeable statistics (:mod:`.stats`).

Runs are bit-identical for any chunking, thread count or back-end: samples are grouped in
seed blocks and their statistics merged over a fixed binary tree. Scale-out over processes
and machines is :mod:`building_sway.ensemble`.
"""

from .engine import (DEFAULT_DT, MonteCarloSettings, run_chunk, run_montecarlo,
                     step_accuracy)
from .stats import EnsembleStatistics, PairwiseReduction, RunningMoments

__all__ = ["DEFAULT_DT", "MonteCarloSettings", "run_montecarlo", "run_chunk", "step_accuracy",
           "EnsembleStatistics", "RunningMoments", "PairwiseReduction"]
