"""gamma and the robustness figures of the paper's controller against Sec. IV-B."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from vo2rig.control.analysis import mu_real_delta, mu_upper_bound

from _hypothesis_budget import examples

# Tolerances. The paper prints gamma, ||M11|| and mu to two digits (+-0.005) and Eq. (11)
# with 2-3 significant digits; re-rounding Eq. (11)'s roots and gain within their printed
# precision moves ||M11|| by about +-0.004 and the mu bound by about +-0.01 (checked
# offline by random re-rounding). Our mu is the complex-delta D-scaling bound, which is an
# upper bound on the real-delta mu the paper's D-K iteration estimates. Hence the bands
# below (those of the acceptance criteria): +-0.03 on ||M11||, +-0.04 on mu.


def test_hinf_gamma_matches_the_paper(designs: dict) -> None:
    gamma = designs["hinf"].report["gamma"]
    # Same interconnection => the optimum cannot exceed the 0.118 the paper achieved; the
    # paper's figure sits ~3 % above ours, as a bisection stopped at a few-% tolerance would.
    assert 0.11 <= gamma <= 0.118 * 1.001
    assert designs["hinf"].report["nominal_performance"] == pytest.approx(gamma, rel=1e-3)


def test_paper_controller_robust_stability_norm(designs: dict) -> None:
    r = designs["hinf-paper"].report
    assert abs(r["m11_hinf"] - 0.26) <= 0.03
    assert r["m11_hinf"] < 1  # robustly stable for |delta| <= 1


def test_paper_controller_robust_performance_mu(designs: dict) -> None:
    r = designs["hinf-paper"].report
    assert abs(r["mu_peak"] - 0.32) <= 0.04
    # mu over the full structure bounds both of its diagonal blocks
    assert r["mu_peak"] >= max(r["m11_hinf"], r["nominal_performance"]) - 1e-9
    # the paper's 0.32 is bracketed by the exact real-delta mu and the complex-delta bound
    assert r["mu_peak_real_delta"] <= 0.32 <= r["mu_peak"]


def test_all_controllers_robustly_stable_with_margin(designs: dict) -> None:
    for name, d in designs.items():
        r = d.report
        assert r["m11_hinf"] < 0.35, name
        assert r["mu_peak"] < 0.45, name
        assert r["gain_margin_db"] > 10 and r["phase_margin_deg"] > 55, name
        assert r["closed_loop_max_pole_abs_worst_delta"] < 0.995, name


def test_hinf_integral_keeps_the_robustness_class(designs: dict) -> None:
    base, integ = designs["hinf"].report, designs["hinf-integral"].report
    assert integ["steady_state"]["integrating"]
    assert integ["m11_hinf"] <= 1.1 * base["m11_hinf"]
    assert integ["mu_peak"] <= 1.1 * base["mu_peak"]
    assert integ["nominal_performance"] <= 1.1 * base["nominal_performance"]


# Entries of a closed-loop frequency response: exact zeros or magnitudes 1e-3..10 (subnormal
# floats make LAPACK's SVD fail to converge and are not physical here).
_cplx = st.one_of(
    st.just(0j),
    st.complex_numbers(min_magnitude=1e-3, max_magnitude=10, allow_nan=False,
                       allow_infinity=False),
)


@pytest.mark.slow
@settings(max_examples=examples(60), deadline=None)
@given(arrays(np.complex128, (3, 5), elements=_cplx), st.floats(-3, 3))
def test_mu_bound_properties(M: np.ndarray, logd: float) -> None:
    mu, _ = mu_upper_bound(M)
    smax = np.linalg.svd(M, compute_uv=False)[0]
    lower = max(abs(M[0, 0]), np.linalg.svd(M[1:, 1:], compute_uv=False)[0])
    assert lower - 1e-9 * (1 + smax) <= mu <= smax + 1e-9 * (1 + smax)
    # invariant under the scalings it minimises over
    d = np.exp(logd)
    Md = M.copy()
    Md[0, 1:] *= d
    Md[1:, 0] /= d
    assert abs(mu_upper_bound(Md)[0] - mu) <= 1e-5 * (1 + smax)


@pytest.mark.slow
@settings(max_examples=examples(40), deadline=None)
@given(arrays(np.complex128, (3, 5), elements=_cplx))
def test_real_delta_mu_is_attained_by_a_destabilising_perturbation(M: np.ndarray) -> None:
    """At k = 1/mu there is a real delta (|delta| <= k) and a Delta_f (sigma_max = k) that make
    I - M Delta singular, and mu_real never exceeds the complex-delta bound."""
    mu = mu_real_delta(M)
    assert mu <= mu_upper_bound(M)[0] * (1 + 1e-6) + 1e-12
    # mu_real_delta resolves mu down to 1e-9 of max|M| and reports 0 below that
    floor = 1e-9 * float(np.abs(M).max())
    assert mu >= np.linalg.svd(M[1:, 1:], compute_uv=False)[0] * (1 - 1e-6) - floor
    if mu < 1e-9:
        return
    k = 1.0 / mu
    best, arg = -1.0, 0.0
    for d in np.linspace(-k, k, 161):
        if abs(1 - M[0, 0] * d) < 1e-12:
            return  # delta = 1/M11 alone makes I - M Delta singular: destabilising at |d| <= k
        F = M[1:, 1:] + M[1:, :1] * (d / (1 - M[0, 0] * d)) @ M[:1, 1:]
        s = np.linalg.svd(F, compute_uv=False)[0]
        if s > best:
            best, arg = s, d
    F = M[1:, 1:] + M[1:, :1] * (arg / (1 - M[0, 0] * arg)) @ M[:1, 1:]
    U, S, Vh = np.linalg.svd(F)
    delta_f = np.outer(Vh[0].conj(), U[:, 0].conj()) / S[0]  # sigma_max = 1/S[0] <= k
    Delta = np.zeros((5, 3), complex)
    Delta[0, 0] = arg
    Delta[1:, 1:] = delta_f
    assert 1 / S[0] <= k * (1 + 1e-6)
    assert abs(np.linalg.det(np.eye(3) - M @ Delta)) < 1e-6 * (1 + np.abs(M).max()) ** 3
