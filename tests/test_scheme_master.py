"""The scheme-stability prediction (analysis.scheme, generic amplification matrices) against
the divergence the co-simulation master actually shows on the linear test pair."""

from __future__ import annotations

import pytest

from analysis.scheme import LinearSlave, largest_stable_step
from building_sway.testing.linear_pair import LinearPair, observed_growth, write_pair_system
from building_sway.cosim.master import MasterConfig, run_cosim
from building_sway.cosim.system import load_system
from test_cosim_helpers import small_fmus  # noqa: F401

pytestmark = pytest.mark.fmu

STRONG = LinearPair(a1=1.0, k1=10.0, a2=1.0, k2=-10.0)  # stable continuous system


def predicted(pair: LinearPair, algorithm: str) -> float:
    """Largest stable step from analysis.scheme: slaves x' = -a x + k u, y = x, exact ZOH."""
    slaves = [LinearSlave("lag1", [[-pair.a1]], [[pair.k1]], [[1.0]], ("u",), ("y",)),
              LinearSlave("lag2", [[-pair.a2]], [[pair.k2]], [[1.0]], ("u",), ("y",))]
    con = [("lag2", "y", "lag1", "u"), ("lag1", "y", "lag2", "u")]
    return largest_stable_step(slaves, con, algorithm=algorithm, order=["lag1", "lag2"])


@pytest.fixture(scope="module")
def system(small_fmus, tmp_path_factory):
    path = write_pair_system(tmp_path_factory.mktemp("pair") / "strong.ssp", small_fmus["probe"],
                             STRONG, x0=(1.0, 0.0))
    with load_system(path) as sys_:
        yield sys_


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_predicted_threshold_matches_the_masters_within_one_bisection(system, algorithm):
    """Bisect the communication step on the master's own runs (diverging = the recorded
    outputs grow over the run); the final bracket, one bisection wide, holds the step that
    analysis.scheme predicts."""
    h_pred = predicted(STRONG, algorithm)

    def diverges(h: float) -> bool:
        n = 1500
        res = run_cosim(system, MasterConfig(step=h, t_end=n * h, algorithm=algorithm,
                                             record=("lag1.y", "lag2.y"), output_limit=1e12))
        values = res.values()
        return (not res.success) or observed_growth(values, skip=len(values) // 3) > 1.0

    lo, hi = 0.5 * h_pred, 2.0 * h_pred
    assert not diverges(lo) and diverges(hi)
    for _ in range(8):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if diverges(mid) else (mid, hi)
    assert lo <= h_pred <= hi, (lo, h_pred, hi)
