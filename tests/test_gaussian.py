"""Exactness of the Gaussian cubature rules (building_sway.moments.gaussian) against Isserlis' theorem.

For Y = mu + Z, Z ~ N(0, P) (Isserlis / Wick): E[Y_i] = mu_i, E[Y_i Y_j] = mu_i mu_j + P_ij,
E[Y_i Y_j Y_k] = mu_i mu_j mu_k + mu_i P_jk + mu_j P_ik + mu_k P_ij, and
E[Z_a Z_b Z_c Z_d] = P_ab P_cd + P_ac P_bd + P_ad P_bc.
"""

from __future__ import annotations

import itertools
import math

import numba
import numpy as np
import pytest
from numpy.testing import assert_allclose

from building_sway.moments import gaussian


def _random_cov(rng, n, rank=None):
    rank = n if rank is None else rank
    a = rng.normal(size=(n, rank))
    return a @ a.T


def _cubic(rng, n, m):
    """Coefficients of a random vector polynomial f: R^n -> R^m of degree 3."""
    return (rng.normal(size=m), rng.normal(size=(m, n)), rng.normal(size=(m, n, n)),
            rng.normal(size=(m, n, n, n)))


def _f(y, c):
    c0, c1, c2, c3 = c
    return (c0 + np.einsum("mi,...i->...m", c1, y) + np.einsum("mij,...i,...j->...m", c2, y, y)
            + np.einsum("mijk,...i,...j,...k->...m", c3, y, y, y))


def _grad_f(y, c):
    _, c1, c2, c3 = c
    g2 = c2 + np.swapaxes(c2, 1, 2)
    g3 = c3 + np.einsum("mjlk->mljk", c3) + np.einsum("mjkl->mljk", c3)  # d/dy_l
    return (c1 + np.einsum("mlj,...j->...ml", g2, y)
            + np.einsum("mljk,...j,...k->...ml", g3, y, y))


def _moments(mu, P):
    """(E[Y_i Y_j], E[Y_i Y_j Y_k]) by Isserlis."""
    m2 = np.outer(mu, mu) + P
    m3 = (np.einsum("i,j,k->ijk", mu, mu, mu) + np.einsum("i,jk->ijk", mu, P)
          + np.einsum("j,ik->ijk", mu, P) + np.einsum("k,ij->ijk", mu, P))
    return m2, m3


def _exact_f(mu, P, c):
    c0, c1, c2, c3 = c
    m2, m3 = _moments(mu, P)
    return c0 + c1 @ mu + np.einsum("mij,ij->m", c2, m2) + np.einsum("mijk,ijk->m", c3, m3)


def _exact_grad(mu, P, c):
    _, c1, c2, c3 = c
    g2 = c2 + np.swapaxes(c2, 1, 2)
    g3 = c3 + np.einsum("mjlk->mljk", c3) + np.einsum("mjkl->mljk", c3)
    m2, _ = _moments(mu, P)
    return c1 + np.einsum("mlj,j->ml", g2, mu) + np.einsum("mljk,jk->ml", g3, m2)


def _double_factorial_moment(k: int) -> float:
    """E[xi^k] for xi ~ N(0, 1): 0 for odd k, (k - 1)!! for even k."""
    return 0.0 if k % 2 else float(math.prod(range(k - 1, 0, -2)))


@pytest.mark.parametrize("rule,degree", [("degree3", 3), ("degree5", 5)])
@pytest.mark.parametrize("n", [1, 2, 3, 7])
def test_unit_rule_integrates_all_monomials_up_to_its_degree(rule, degree, n):
    xi, w = gaussian.unit_rule(n, rule)
    assert_allclose(w.sum(), 1.0, rtol=1e-14, atol=1e-14)
    for total in range(degree + 1):
        for powers in itertools.product(range(total + 1), repeat=n):
            if sum(powers) != total:
                continue
            exact = math.prod(_double_factorial_moment(p) for p in powers)
            got = float(w @ np.prod(xi ** np.array(powers), axis=1))
            assert_allclose(got, exact, rtol=1e-13, atol=1e-13, err_msg=f"powers {powers}")


def test_degree3_rule_is_not_exact_beyond_degree_3():
    """E[xi_1^4] = 3 but the 2n-point rule gives n: the exactness claim is sharp."""
    xi, w = gaussian.unit_rule(4, "degree3")
    assert abs(float(w @ xi[:, 0] ** 4) - 3.0) > 0.5


@pytest.mark.parametrize("rule", ["degree3", "degree5"])
@pytest.mark.parametrize("rank", [5, 3, 1, 0])
def test_expect_cubic_and_gradient_exact_including_singular_cov(rule, rank):
    rng = np.random.default_rng(10 + rank)
    n, m = 5, 3
    mu = rng.normal(size=n)
    P = _random_cov(rng, n, rank) if rank else np.zeros((n, n))
    c = _cubic(rng, n, m)
    got = gaussian.expect(_f, mu, P, c, rule=rule)
    got_grad = gaussian.expect_gradient(_grad_f, mu, P, c, rule=rule)
    assert_allclose(got, _exact_f(mu, P, c), rtol=1e-11, atol=1e-11)
    assert_allclose(got_grad, _exact_grad(mu, P, c), rtol=1e-11, atol=1e-11)


def test_zero_covariance_gives_the_value_at_the_mean():
    rng = np.random.default_rng(3)
    mu = rng.normal(size=4)
    c = _cubic(rng, 4, 2)
    assert_allclose(gaussian.expect(_f, mu, np.zeros((4, 4)), c), _f(mu, c), rtol=1e-13,
                    atol=1e-13)


def test_degree5_rule_fourth_moments_and_gaussian_identity_4_14():
    """Isserlis at order 4, and Eq. (4.14) E[Z f(Z)] = E[Z Z^T] E[grad f(Z)] for cubic f
    (a degree-4 integrand on the left)."""
    rng = np.random.default_rng(4)
    n = 4
    P = _random_cov(rng, n)
    zero = np.zeros(n)
    got = gaussian.expect(lambda z: np.einsum("...a,...b,...c,...d->...abcd", z, z, z, z), zero,
                          P, rule="degree5")
    exact = (np.einsum("ab,cd->abcd", P, P) + np.einsum("ac,bd->abcd", P, P)
             + np.einsum("ad,bc->abcd", P, P))
    assert_allclose(got, exact, rtol=1e-11, atol=1e-11)
    c = _cubic(rng, n, 2)
    lhs = gaussian.expect(lambda z: np.einsum("...i,...m->...im", z, _f(z, c)), zero, P,
                          rule="degree5")
    rhs = P @ gaussian.expect_gradient(_grad_f, zero, P, c, rule="degree5").T
    assert_allclose(lhs, rhs, rtol=1e-11, atol=1e-11)


def test_expect_broadcasts_over_leading_axes():
    rng = np.random.default_rng(5)
    n = 3
    mus = rng.normal(size=(4, 2, n))
    covs = np.stack([[_random_cov(rng, n, r) for r in (3, 1)] for _ in range(4)])
    c = _cubic(rng, n, 2)
    got = gaussian.expect(_f, mus, covs, c)
    assert got.shape == (4, 2, 2)
    for i in range(4):
        for j in range(2):
            assert_allclose(got[i, j], _exact_f(mus[i, j], covs[i, j], c), rtol=1e-11,
                            atol=1e-11)


def test_psd_factor_reproduces_singular_cov_and_rejects_indefinite():
    rng = np.random.default_rng(6)
    for rank in (0, 1, 3, 4):
        P = _random_cov(rng, 4, rank) if rank else np.zeros((4, 4))
        S = gaussian.psd_factor(P)
        assert_allclose(S @ S.T, P, rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match="not positive semi-definite"):
        gaussian.psd_factor(np.diag([1.0, -0.1]))
    # rounding-level negative eigenvalues are clipped, not rejected
    S = gaussian.psd_factor(np.diag([1.0, -1e-17]))
    assert_allclose(S @ S.T, np.diag([1.0, 0.0]), rtol=0.0, atol=1e-16)


@pytest.mark.slow
def test_compiled_kernels_match_numpy():
    rng = np.random.default_rng(7)
    n = 5
    mu = rng.normal(size=n)
    P = _random_cov(rng, n, 3)
    xi, w = gaussian.unit_rule(n, "degree3")

    @numba.njit
    def points(mu, P, xi):
        S = gaussian.psd_factor_into(P, np.empty_like(P))
        return S, gaussian.rule_points_into(mu, S, xi, np.empty_like(xi))

    S, pts = points(mu, P, xi)
    assert_allclose(S @ S.T, P, rtol=1e-12, atol=1e-12)
    assert_allclose(pts, mu + xi @ S.T, rtol=1e-14, atol=1e-14)
    assert_allclose(w @ pts, mu, rtol=1e-12, atol=1e-12)
    assert_allclose((pts - mu).T @ (w[:, None] * (pts - mu)), P, rtol=1e-12, atol=1e-12)


def test_bad_inputs_raise():
    with pytest.raises(ValueError, match="rule"):
        gaussian.unit_rule(3, "degree7")
    with pytest.raises(ValueError, match="dim"):
        gaussian.unit_rule(0)
    with pytest.raises(ValueError, match="cov has shape"):
        gaussian.sigma_points(np.zeros(3), np.zeros((2, 2)))
