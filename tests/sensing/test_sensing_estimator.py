"""The online estimator: validity, clamping, the latched sensing fault, tick cost."""

from __future__ import annotations

import math
import time
import tracemalloc

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vo2rig.sensing.calibration import CalibrationResult
from vo2rig.sensing.config import SensingConfig
from vo2rig.sensing.estimator import Estimator
from vo2rig.sensing.model_file import SensingModels

from _hypothesis_budget import examples

MODELS = ("polynomial", "preisach")


@pytest.fixture(scope="module")
def models(synth_result: CalibrationResult) -> SensingModels:
    return synth_result.models


def _mid_r(models: SensingModels) -> float:
    lo, hi = models.valid_resistance_ohm
    return math.sqrt(lo * hi)


@pytest.mark.parametrize("model", MODELS)
def test_valid_sample_in_range(models: SensingModels, model: str) -> None:
    est = Estimator(models, SensingConfig(model=model))  # type: ignore[arg-type]
    d = est.update(_mid_r(models))
    assert est.valid and est.fault is None
    assert 5 < d < 65


@pytest.mark.parametrize("model", MODELS)
def test_within_margin_is_valid_but_clamped(models: SensingModels, model: str) -> None:
    cfg = SensingConfig(model=model, range_margin_decades=0.05)  # type: ignore[arg-type]
    est = Estimator(models, cfg)
    lo, hi = models.valid_resistance_ohm
    at_end = est.update(lo)
    est.reset()
    beyond = est.update(lo * 10**-0.04)
    assert est.valid
    assert beyond == pytest.approx(at_end)


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("side", ["high", "low"])
def test_out_of_range_is_flagged_and_clamped(models: SensingModels, model: str, side: str
                                            ) -> None:
    cfg = SensingConfig(model=model, range_margin_decades=0.05)  # type: ignore[arg-type]
    est = Estimator(models, cfg)
    lo, hi = models.valid_resistance_ohm
    end, outside = (hi, hi * 10) if side == "high" else (lo, lo / 10)
    d_end = est.update(end)
    d_out = est.update(outside)
    assert not est.valid
    assert d_out == pytest.approx(d_end)
    d_lo, d_hi = models.deflection_range_um
    assert d_lo <= d_out <= d_hi


@pytest.mark.parametrize("bad", [math.nan, 0.0, -120.0, -math.inf])
def test_nan_and_non_positive_hold_the_last_estimate(models: SensingModels, bad: float) -> None:
    est = Estimator(models, SensingConfig(model="preisach"))
    d = est.update(_mid_r(models))
    assert est.update(bad) == d
    assert not est.valid and est.invalid_count == 1 and est.fault is None


def test_fault_after_n_consecutive_invalid_samples_and_latched(models: SensingModels) -> None:
    est = Estimator(models, SensingConfig(max_invalid_samples=8))
    est.update(_mid_r(models))
    for _ in range(7):
        est.update(1.2e6)
    assert est.fault is None and est.invalid_count == 7
    est.update(1.2e6)
    lo, hi = models.valid_resistance_ohm
    assert est.fault == (f"self-sensing: resistance 1.2e+06 ohm outside calibrated range "
                         f"{lo:.3g}..{hi:.3g} ohm for 8 samples")
    est.update(_mid_r(models))  # the sensor recovers: valid again, but the fault stays latched
    assert est.valid and est.fault is not None
    est.reset()
    assert est.fault is None and est.invalid_count == 0


def test_interrupted_invalid_run_does_not_fault(models: SensingModels) -> None:
    est = Estimator(models, SensingConfig(max_invalid_samples=3))
    for _ in range(10):
        est.update(math.nan)
        est.update(math.nan)
        est.update(_mid_r(models))
    assert est.fault is None


def test_fault_message_for_nan(models: SensingModels) -> None:
    est = Estimator(models, SensingConfig(max_invalid_samples=2))
    est.update(math.nan)
    est.update(math.nan)
    assert est.fault == "self-sensing: resistance nan ohm is not a positive number for 2 samples"


def test_before_any_valid_sample_reports_the_cold_end(models: SensingModels) -> None:
    est = Estimator(models)
    assert not est.valid
    d = est.update(math.nan)
    assert d == pytest.approx(Estimator(models).update(models.valid_resistance_ohm[1]))


def test_feedforward_lookup(models: SensingModels) -> None:
    est = Estimator(models)
    curve = est.feedforward_curve()
    assert curve is not None
    d, t = curve
    assert est.temperature_for(35.0) == pytest.approx(float(np.interp(35.0, d, t)))
    assert est.temperature_for(-100.0) == t[0] and est.temperature_for(1e9) == t[-1]
    assert est.temperature_for(math.nan) == t[0]


@pytest.mark.parametrize("model", MODELS)
def test_update_is_cheap(models: SensingModels, model: str) -> None:
    est = Estimator(models, SensingConfig(model=model))  # type: ignore[arg-type]
    lo, hi = models.valid_resistance_ohm
    rs = np.geomspace(lo, hi, 2000)
    rs = np.concatenate([rs, rs[::-1]]).tolist()
    start = time.process_time()  # CPU time: preemption on a loaded machine does not count
    for r in rs:
        est.update(r)
    per_call = (time.process_time() - start) / len(rs)
    assert per_call < 1e-4  # 100 us: a fraction of the 125 ms tick (typ. a few us)


@pytest.mark.parametrize("model", MODELS)
def test_update_keeps_no_memory(models: SensingModels, model: str) -> None:
    est = Estimator(models, SensingConfig(model=model))  # type: ignore[arg-type]
    lo, hi = models.valid_resistance_ohm
    rs = np.geomspace(lo / 2, hi * 2, 500).tolist() + [math.nan, -1.0]
    for r in rs:  # warm up: the fault message is formatted once, on the first fault
        est.update(r)
    est.reset()
    many = rs * 4
    # the least of three passes: another thread of the process (pytest-xdist's I/O) may
    # allocate while one is traced, never less
    grown, peaked = [], []
    for _ in range(3):
        tracemalloc.start()
        try:
            base, _ = tracemalloc.get_traced_memory()
            for r in many:
                est.update(r)
            current, peak = tracemalloc.get_traced_memory()
        finally:
            tracemalloc.stop()
        grown.append(current - base)
        peaked.append(peak - base)
    assert min(grown) < 512  # nothing kept: no history, no growing state
    assert min(peaked) < 2048  # only transient floats (and the one fault message)


@settings(max_examples=examples(300), deadline=None)
@given(st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=1, max_size=40),
       st.sampled_from(MODELS))
def test_output_always_finite_and_within_calibrated_deflection(
    models: SensingModels, samples: list[float], model: str
) -> None:
    est = Estimator(models, SensingConfig(model=model))  # type: ignore[arg-type]
    d_lo, d_hi = models.deflection_range_um
    for r in samples:
        d = est.update(r)
        assert math.isfinite(d) and d_lo <= d <= d_hi
        assert est.valid == (r > 0 and math.isfinite(r) and
                             est.x_lo - 0.05 <= math.log10(r) <= est.x_hi + 0.05)


@settings(max_examples=examples(100), deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=2, max_size=30))
def test_preisach_return_point_memory(models: SensingModels, path: list[float]) -> None:
    # Wiping-out / return-point memory: after any excursion inside [a, b] that returns to a
    # previous extreme, the state (and output) is that of the extreme itself.
    lo, hi = models.log10_range
    est = Estimator(models, SensingConfig(model="preisach", deadband_decades=0.0))
    a = lo + 0.2 * (hi - lo)
    b = lo + 0.8 * (hi - lo)
    est.update(10**hi)
    est.update(10**a)
    first = est.update(10**b)
    for f in path:
        est.update(10 ** (a + f * (b - a)))
    again = est.update(10**b)
    assert again == pytest.approx(first, abs=1e-9)
