"""The calibration fit: the paper's polynomial, the Preisach model, their comparison."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from numpy.polynomial import Polynomial

from vo2rig.sensing.calibration import CalibrationResult, fit_all, plot
from vo2rig.sensing.config import SensingConfig
from vo2rig.sensing.estimator import Estimator, make_evaluator
from vo2rig.sensing.model_file import load_models, save_models

from _sensing_synth import program, record

SUMMARY_KEYS = {
    "degree", "input", "max_error_um", "max_error_heating_um", "max_error_cooling_um",
    "mid_range_max_error_um", "within_2um_fraction", "hysteresis_model",
    "hysteresis_model_max_error_um", "hysteresis_model_minor_loop_max_error_um",
    "polynomial_minor_loop_max_error_um",
}


def _hysteresis_free_cycle(p_true: Polynomial, seed: int = 0, noise: float = 1.0
                           ) -> tuple[np.ndarray, ...]:
    """A cycle whose deflection is exactly p_true(log10 R) on both branches (+ noise)."""
    temps = program((20, 85, 20), 0.1)
    n = len(temps)
    top = int(np.argmax(temps))
    phase = np.where(np.arange(n) <= top, temps - 20, temps - 26)  # R lags T on cooling
    x = 5.4 - 2.2 / (1 + np.exp(-(phase - 40) / 3))
    rng = np.random.default_rng(seed)
    d = p_true(x)
    return (np.arange(n) * 0.125, temps, 10**x * (1 + noise * 1e-3 * rng.standard_normal(n)),
            d + noise * 0.1 * rng.standard_normal(n), d)


@pytest.mark.slow
def test_fit_recovers_a_known_polynomial() -> None:
    # A 9th-degree polynomial in the scaled variable over the range actually covered.
    coef = np.array([35.0, -36.0, 1.5, 2.0, -1.0, 0.6, -0.4, 0.3, -0.2, 0.1])
    probe = _hysteresis_free_cycle(Polynomial([0.0]))
    x_lo, x_hi = np.log10(probe[2]).min(), np.log10(probe[2]).max()
    p_true = Polynomial(coef, domain=[x_lo, x_hi])
    # Noise-free: the coefficients themselves come back (in the fit's scaled basis).
    t, temps, r, d, _ = _hysteresis_free_cycle(p_true, noise=0.0)
    fit = fit_all({"t_s": t, "temperature_C": temps, "resistance_ohm": r,
                   "deflection_um": d}).polynomial
    true_scaled = p_true.convert(domain=fit.domain, window=fit.window).coef
    assert np.allclose(fit.coef, true_scaled, atol=0.02)
    # With the sensor noise of the rig (0.1 um, 0.1 % in R) the curve still does.
    t, temps, r, d, _ = _hysteresis_free_cycle(p_true)
    res = fit_all({"t_s": t, "temperature_C": temps, "resistance_ohm": r, "deflection_um": d})
    grid = np.linspace(*res.polynomial.domain, 400)
    assert np.max(np.abs(res.polynomial(grid) - p_true(grid))) < 0.1
    assert res.summary()["max_error_um"] < 0.2


def test_summary_has_the_figures_the_cli_prints(synth_result: CalibrationResult) -> None:
    s = synth_result.summary()
    assert s.keys() >= SUMMARY_KEYS
    assert s["degree"] == 9 and s["input"] == "log10_R" and s["hysteresis_model"] == "preisach"
    json.dumps(s)  # JSON-ready
    assert 0.0 <= s["within_2um_fraction"] <= 1.0
    assert s["max_error_um"] == max(s["max_error_heating_um"], s["max_error_cooling_um"])


def test_log10_r_is_the_better_input(synth_result: CalibrationResult) -> None:
    comp = synth_result.input_comparison
    assert comp["log10_R"] < comp["R"] / 2
    stats = synth_result.models.polynomial.statistics
    assert stats.linear_r_input_max_error_um == pytest.approx(comp["R"])


def test_preisach_beats_the_polynomial_on_synthetic_loops(synth_result: CalibrationResult
                                                          ) -> None:
    s = synth_result.summary()
    # Major loop: at least 2x (measured ~3.5x on this film).
    assert s["hysteresis_model_max_error_um"] <= 0.5 * s["max_error_um"]
    # Minor loops of this relay film: the model is better, but by ~1.5x, not 2x. A major loop
    # alone cannot tell how Preisach thresholds pair up, and this film pairs them differently
    # from the nested pairing the model assumes (see vo2rig/sensing/hysteresis.py).
    assert s["hysteresis_model_minor_loop_max_error_um"] < 0.8 * s[
        "polynomial_minor_loop_max_error_um"]


def test_preisach_beats_the_polynomial_twice_on_the_simulated_film(
    film_result: CalibrationResult, film_minor_inner: object
) -> None:
    s = film_result.summary()
    assert s["degree"] == 9
    assert s["mid_range_max_error_um"] < 2.5  # the acceptance figure
    assert s["hysteresis_model_max_error_um"] <= 0.5 * s["max_error_um"]
    assert s["hysteresis_model_minor_loop_max_error_um"] <= 0.5 * s[
        "polynomial_minor_loop_max_error_um"]
    # A second set of minor loops, nested inside the transition.
    cfg = film_result.config
    from vo2rig.sensing.calibration import evaluate_model

    minor = evaluate_model(make_evaluator(film_result.models, "preisach", cfg.deadband_decades),
                           film_minor_inner, film_result.edges, cfg)
    poly = evaluate_model(make_evaluator(film_result.models, "polynomial"),
                          film_minor_inner, film_result.edges, cfg)
    assert minor.max_um <= 0.5 * poly.max_um


def test_estimator_reproduces_the_fit_figures(film_result: CalibrationResult, tmp_path: Path
                                              ) -> None:
    # Through the file and the online estimator, the errors are the ones reported.
    path = save_models(tmp_path / "m.yaml", film_result.models)
    est = Estimator(load_models(path), SensingConfig(model="preisach"))
    rec = film_result.minor_loop
    assert rec is not None
    out = np.array([est.update(r) for r in rec.resistance_ohm.tolist()])
    assert np.allclose(out, film_result.hysteresis_minor.estimate_um)  # type: ignore[union-attr]
    assert est.fault is None


def test_fit_tolerates_dropped_samples(synth_major: object) -> None:
    rec = synth_major
    r = rec.resistance_ohm.copy()  # type: ignore[attr-defined]
    r[::97] = np.nan
    r[5::211] = -1.0
    bad = type(rec)(rec.t_s, rec.temperature_C, r, rec.deflection_um)  # type: ignore[attr-defined]
    res = fit_all(bad)
    assert res.dropped_samples == int(np.isnan(r).sum() + (r < 0).sum())
    assert res.summary()["max_error_um"] < 2.0


def test_feedforward_curve_is_monotone_and_spans_the_range(synth_result: CalibrationResult
                                                           ) -> None:
    ff = synth_result.models.feedforward
    assert ff is not None
    d, t = np.array(ff.deflection_um), np.array(ff.temperature_C)
    assert np.all(np.diff(d) > 0) and np.all(np.diff(t) > 0)
    assert d[0] < 3 and d[-1] > 67
    # Between the heating and cooling temperatures for mid deflection.
    t35 = np.interp(35.0, d, t)
    assert 60 < t35 < 70


def test_plot_writes_a_png(synth_result: CalibrationResult, tmp_path: Path) -> None:
    out = plot(synth_result, tmp_path / "fig3.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_noise_free_and_noisy_fits_agree(synth_film: object) -> None:
    temps = program((20, 85, 20), 0.1)
    truth = synth_film.run(temps)  # type: ignore[attr-defined]
    clean = fit_all(record(truth, temps, deflection_noise_um=0, resistance_noise=0,
                           temperature_noise_C=0))
    noisy = fit_all(record(truth, temps, seed=4))
    grid = np.linspace(*clean.polynomial.domain, 200)
    assert np.max(np.abs(clean.polynomial(grid) - noisy.polynomial(grid))) < 0.15
