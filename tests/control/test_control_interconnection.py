"""The Fig. 4(b) generalised plant against hand-derived transfer functions."""

from __future__ import annotations

import control as ct
import numpy as np
import pytest

from vo2rig.control.config import ControlConfig, WeightConfig
from vo2rig.control.controllers import paper_controller
from vo2rig.control.conventions import PLANT_SIGN
from vo2rig.control.models import P_INPUTS, P_OUTPUTS, discrete_plant, generalised_plant

W = np.array([1e-3, 0.04, 0.7, 3.0, 25.0, 300.0])  # rad/s


def _resp(sys: ct.StateSpace, w: np.ndarray) -> np.ndarray:
    return np.asarray(sys(1j * w)).reshape(sys.noutputs, sys.ninputs, w.size)


def _hand(cfg: ControlConfig, s: np.ndarray) -> dict[tuple[str, str], np.ndarray]:
    """Each entry of P written out from the block diagram, by hand."""
    m = cfg.model

    def weight(wc: WeightConfig) -> np.ndarray:  # gain prod(s/z+1)/prod(s/p+1)
        num = np.prod([s / z + 1 for z in wc.zeros_rad_s], axis=0) if wc.zeros_rad_s else 1.0
        den = np.prod([s / p + 1 for p in wc.poles_rad_s], axis=0)
        return wc.gain * num / den

    wu, wd, we = weight(cfg.weights.wu), weight(cfg.weights.wd), weight(cfg.weights.we)
    wn1, wn2 = weight(cfg.weights.wn1), weight(cfg.weights.wn2)
    pade = (1 - m.dead_time_s / 2 * s) / (1 + m.dead_time_s / 2 * s)
    g = m.kc_um_per_C * pade * PLANT_SIGN * m.gain_C_per_A / (m.tau_s * s + 1)  # I -> y
    zero = np.zeros_like(s)
    return {
        ("e_w", "d"): -we * g * wd, ("e_w", "n1"): -we * wn1, ("e_w", "n2"): zero,
        ("e_w", "y_ref"): we, ("e_w", "i_c"): -we * g,
        ("u_w", "d"): zero, ("u_w", "n1"): zero, ("u_w", "n2"): zero,
        ("u_w", "y_ref"): zero, ("u_w", "i_c"): wu,
        ("e_meas", "d"): -g * wd, ("e_meas", "n1"): -wn1, ("e_meas", "n2"): -wn2,
        ("e_meas", "y_ref"): 1 + zero, ("e_meas", "i_c"): -g,
    }


def test_nominal_plant_matches_hand_derived_transfer_functions(cfg: ControlConfig) -> None:
    P = generalised_plant(cfg, uncertainty=False)
    H = _resp(P, W)
    hand = _hand(cfg, 1j * W)
    for (out, inp), expected in hand.items():
        got = H[P_OUTPUTS[1:].index(out), P_INPUTS[1:].index(inp)]
        np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-12, err_msg=f"{out}<-{inp}")


@pytest.mark.parametrize("delta", [-1.0, -0.3, 0.5, 1.0])
def test_delta_channel_is_an_exact_lft_of_the_time_constant(
    cfg: ControlConfig, delta: float
) -> None:
    """F_u(P, delta) equals the plant rebuilt with tau = 25 (1 + 0.2 delta)."""
    P = _resp(generalised_plant(cfg), W)
    direct = _resp(generalised_plant(cfg, delta=delta, uncertainty=False), W)
    for k in range(W.size):
        M = P[:, :, k]
        fu = M[1:, 1:] + M[1:, :1] * delta / (1 - M[0, 0] * delta) @ M[:1, 1:]
        np.testing.assert_allclose(fu, direct[:, :, k], rtol=1e-9, atol=1e-12)


def test_m11_is_the_scaled_sensitivity(cfg: ControlConfig) -> None:
    """By hand: M11 = -(rho tau s / (tau s + 1)) S(s), S = 1 / (1 + G K)."""
    K = paper_controller(cfg)
    M = generalised_plant(cfg).lft(K.to_control())
    m11 = _resp(M, W)[0, 0]
    s = 1j * W
    m = cfg.model
    pade = (1 - m.dead_time_s / 2 * s) / (1 + m.dead_time_s / 2 * s)
    g = m.kc_um_per_C * pade * PLANT_SIGN * m.gain_C_per_A / (m.tau_s * s + 1)
    S = 1 / (1 + g * K.freqresp(s))
    expected = -(m.tau_uncertainty * m.tau_s * s / (m.tau_s * s + 1)) * S
    np.testing.assert_allclose(m11, expected, rtol=1e-8)


def test_realisation_matches_the_papers_printed_matrices(cfg: ControlConfig) -> None:
    """The legible parts of the paper's P(s): its A's diagonal (the plant and weight poles),
    and its B/C entries 10.8 (Wu), 19.8 (Wn), 10.67 (Pade) as partial-fraction residues."""
    P = generalised_plant(cfg)
    paper_diag = [-0.04, -10, -10, -5.33, -100, -100, -1]
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(P.A).real), np.sort(paper_diag),
                               atol=0.005)
    s = np.array([7.0j])
    # Wu = 1.2 - 10.8/(s + 10); Wn = 0.2 - 19.8/(s + 100); Pade = -1 + 10.67/(s + 5.33)
    wu = _hand(cfg, s)[("u_w", "i_c")]
    np.testing.assert_allclose(wu, 1.2 - 10.8 / (s + 10), rtol=1e-12)
    wn = -_hand(cfg, s)[("e_meas", "n2")]
    np.testing.assert_allclose(wn, 0.2 - 19.8 / (s + 100), rtol=1e-12)
    # Kc * A0 / tau: the paper's 0.24 (x) 50 / 25 in its scaled temperature state
    assert cfg.model.kc_um_per_C / cfg.model.tau_s == pytest.approx(0.236)


def test_discrete_plant_is_zoh_with_three_tick_dead_time(cfg: ControlConfig) -> None:
    A, B, C = discrete_plant(cfg.model, 0.125)
    Gd = ct.ss(A, B, C, 0, 0.125)
    m = cfg.model
    g = ct.sample_system(ct.tf([m.kc_um_per_C * PLANT_SIGN * m.gain_C_per_A], [m.tau_s, 1]),
                         0.125, "zoh")
    ref = g * ct.tf([1], [1, 0, 0, 0], 0.125)
    z = np.exp(1j * np.array([0.01, 0.3, 2.0, 20.0]) * 0.125)
    np.testing.assert_allclose(np.asarray(Gd(z)).ravel(), np.asarray(ref(z)).ravel(), rtol=1e-10)


def test_fractional_dead_time_interpolates_between_ticks(cfg: ControlConfig) -> None:
    """0.4375 s = 3.5 ticks: the step response lies between the 3- and 4-tick responses."""
    import dataclasses

    def step(dead: float) -> np.ndarray:
        model = dataclasses.replace(cfg.model, dead_time_s=dead)
        A, B, C = discrete_plant(model, 0.125)
        x = np.zeros(A.shape[0])
        out = []
        for _ in range(12):
            out.append(float(C[0] @ x))
            x = A @ x + B[:, 0]
        return np.array(out)

    y3, y35, y4 = step(0.375), step(0.4375), step(0.5)
    assert np.all(y3 - 1e-12 <= y35) and np.all(y35 <= y4 + 1e-12)  # negative gain: y falls
    assert y35[4] == pytest.approx(0.5 * (y3[4] + y4[4]), rel=0.01)
