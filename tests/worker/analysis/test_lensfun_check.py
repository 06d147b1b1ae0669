"""The lensfun check's tolerance: the displacement's error with the k1-k2 covariance."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lensprint.worker.analysis.lensfun_check import compare_with_lensfun, displacement_std

HALF_DIAGONAL_PX = 1250.0


def test_displacement_std_without_correlation_is_the_marginal_rule():
    r, s1, s2 = 0.9, 0.004, 0.003
    marginal = math.sqrt(r**6 * s1**2 + r**10 * s2**2)
    assert displacement_std(r, s1, s2, None) == pytest.approx(marginal, rel=1e-12)
    assert displacement_std(r, s1, s2, 0.0) == pytest.approx(marginal, rel=1e-12)
    assert displacement_std(r, s1, s2, float("nan")) == pytest.approx(marginal, rel=1e-12)
    assert displacement_std(r, None, None, -0.9) == 0.0


def test_displacement_std_matches_sampled_k_pairs():
    # The propagated variance is the variance of k1 r^3 + k2 r^5 over draws of
    # correlated (k1, k2): the rule the docstring states, checked by sampling.
    rng = np.random.default_rng(20261218)
    s1, s2, rho, r = 0.0039, 0.0029, -0.998, 0.98
    cov = np.array([[s1 * s1, rho * s1 * s2], [rho * s1 * s2, s2 * s2]])
    k = rng.multivariate_normal([0.0, 0.0], cov, size=400_000)
    sampled = np.std(k[:, 0] * r**3 + k[:, 1] * r**5)
    assert displacement_std(r, s1, s2, rho) == pytest.approx(sampled, rel=0.01)


def test_correlation_is_clipped_and_exact_cancellation_is_zero():
    # r^3 s1 = r^5 s2 at r = 1 with equal stds: rho = -1 cancels to 0, never NaN.
    assert displacement_std(1.0, 0.01, 0.01, -1.0) == 0.0
    assert displacement_std(1.0, 0.01, 0.01, -3.0) == 0.0
    assert displacement_std(1.0, 0.01, 0.01, 3.0) == pytest.approx(0.02, rel=1e-12)


def test_traded_k1_k2_tightens_the_tolerance_so_a_contradicted_claim_is_flagged():
    # Stds like a simulated facade's fit (k1 and k2 traded along their degenerate
    # direction); the claimed lens differs by ~19 px at the worst radius.
    measured, claimed = (-0.060, 0.010), (-0.075, 0.005)
    stds = (0.0039, 0.0029)
    marginal = compare_with_lensfun(*measured, *stds, claimed, HALF_DIAGONAL_PX)
    traded = compare_with_lensfun(*measured, *stds, claimed, HALF_DIAGONAL_PX,
                                  k1_k2_correlation=-0.998)
    assert marginal.difference_px == traded.difference_px
    assert traded.tolerance_px < marginal.tolerance_px
    assert marginal.consistent and not traded.consistent


def test_a_lens_agreeing_with_lensfun_stays_consistent_with_any_correlation():
    for rho in (-0.999, -0.5, 0.0, 0.7, None):
        agreement = compare_with_lensfun(-0.075, 0.005, 0.004, 0.003, (-0.074, 0.0045),
                                         HALF_DIAGONAL_PX, k1_k2_correlation=rho)
        assert agreement.consistent
