"""Reference generators (exact values at given times) and metric formulas."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vo2rig.experiments.metrics import (
    run_metrics,
    spectrum,
    steady_state_error,
    steady_state_unsaturated,
)
from vo2rig.experiments.programs import (
    MultisineProgram,
    PiecewiseProgram,
    StepProgram,
    current_steps_knots,
    sweep_knots,
)


def test_step_program_values() -> None:
    p = StepProgram([20.0, 40.0, 55.0], hold_s=15.0)
    assert p.duration_s == 45.0
    assert [p.reference(t) for t in (0.0, 14.999, 15.0, 29.9, 30.0, 44.9)] == [
        20, 20, 40, 40, 55, 55]
    assert p.disturbance(3.0) == 0.0


def test_multisine_exact_values_and_peak() -> None:
    p = MultisineProgram([0.001, 0.005, 0.01], 20.0, 35.0, 1000.0)
    assert p.duration_s == 1000.0 and p.scored_from_s == 0.0
    a = p.amplitudes_um[0]
    t = 123.4
    expected = 35.0 + a * sum(math.sin(2 * math.pi * f * t) for f in (0.001, 0.005, 0.01))
    assert p.reference(t) == pytest.approx(expected, abs=1e-12)
    assert p.reference(0.0) == 35.0
    ts = np.arange(0, 1000, 0.125)
    ys = np.array([p.reference(t) for t in ts])
    assert np.max(np.abs(ys - 35.0)) == pytest.approx(20.0, abs=0.01)


def test_multisine_initial_hold_then_sines() -> None:
    p = MultisineProgram([0.01], 20.0, 35.0, 100.0, noise_max_A=0.01, initial_s=30.0)
    assert p.duration_s == 130.0 and p.scored_from_s == 30.0
    assert p.reference(0.0) == p.reference(29.9) == 35.0
    assert p.disturbance(10.0) == 0.0  # no noise during the hold
    assert p.reference(30.0 + 25.0) == pytest.approx(55.0)  # sin(pi/2) at a quarter period


def test_multisine_noise_is_bounded_seeded_and_white() -> None:
    p = MultisineProgram([0.001], 20.0, 35.0, 1000.0, noise_max_A=0.01, noise_seed=7)
    q = MultisineProgram([0.001], 20.0, 35.0, 1000.0, noise_max_A=0.01, noise_seed=7)
    d = np.array([p.disturbance(k * 0.125) for k in range(8000)])
    assert np.all(np.abs(d) <= 0.01)
    assert d.std() == pytest.approx(0.01 / math.sqrt(3), rel=0.05)
    assert abs(np.corrcoef(d[:-1], d[1:])[0, 1]) < 0.05  # white: no lag-1 correlation
    assert [q.disturbance(k * 0.125) for k in range(50)] == d[:50].tolist()


def test_piecewise_ramps_and_holds() -> None:
    p = PiecewiseProgram(sweep_knots(20.0, [85.0], 0.1, 100.0, 50.0))
    assert p.reference(0.0) == 20.0
    assert p.reference(50.0) == 20.0
    assert p.reference(50.0 + 325.0) == pytest.approx(52.5)
    assert p.reference(50.0 + 650.0 + 50.0) == 85.0
    assert p.duration_s == 50 + 650 + 100 + 650 + 100
    minor = PiecewiseProgram(sweep_knots(20.0, [70.0, 55.0], 1.0, 0.0, 0.0))
    assert [minor.reference(t) for t in (0.0, 50.0, 65.0, 100.0)] == [20.0, 70.0, 55.0, 20.0]


def test_current_steps() -> None:
    p = PiecewiseProgram(current_steps_knots([-0.2, -0.4], 100.0, 50.0), mode="current")
    assert p.reference(10.0) == 0.0
    assert p.reference(60.0) == -0.2
    assert p.reference(149.9) == -0.2
    assert p.reference(151.0) == 0.0
    assert p.reference(210.0) == -0.4
    assert p.duration_s == 350.0  # ends with a rest at 0 A


def test_metric_formulas_on_hand_made_arrays() -> None:
    t = np.arange(8) * 1.0
    ref = np.array([1.0, 1, 1, 1, 2, 2, 2, 2])
    act = np.array([0.0, 0.5, 1, 1, 1, 1.5, 2, 3])
    m = run_metrics(t, ref, act, act + 0.1, np.array([0.0, 0.002, -0.002, 0, 0, 0, 0, 0]),
                    step=(4.0, [1.0, 2.0], 2.0))
    e = ref - act
    assert m["rmse_um"] == pytest.approx(math.sqrt(np.mean(e**2)))
    assert m["max_error_um"] == 1.0
    # last 2 s of each 4 s step: step 1 errors (0, 0) -> 0; step 2 errors (0, -1) -> 0.5
    assert m["steady_state_error_um"] == pytest.approx(0.25)
    assert m["effort_sd_ma"] == pytest.approx(np.std([0, 2, -2, 0, 0, 0, 0, 0]))
    assert m["self_sensing_rmse_um"] == pytest.approx(0.1)
    assert steady_state_error(t, e, 4.0, 2, 2.0) == pytest.approx(0.25)


def test_spectrum_finds_a_sine() -> None:
    t = np.arange(8000) * 0.125
    e = 0.5 * np.sin(2 * np.pi * 0.01 * t)
    f, a = spectrum(e, 0.125)
    assert f[np.argmax(a)] == pytest.approx(0.01)
    assert a.max() == pytest.approx(0.5, rel=1e-3)


def test_steady_state_error_counts_only_the_steps_with_room_at_the_actuator() -> None:
    # three 10 s steps, settle 5 s: step 0 misses by 2 um with the current at 0.5 A,
    # step 1 by 3 um with the current at 95 % of the 1.2 A limit, step 2 by 0.2 um
    t = np.arange(0, 30, 0.125)
    e = np.select([t < 10, t < 20], [2.0, 3.0], 0.2)
    current = np.select([t < 10, t < 20], [0.5, 1.14], -0.3)
    out = steady_state_unsaturated(t, e, current, 10.0, 3, 5.0, -1.2, 1.2)
    assert out["steady_state_error_unsaturated_max_um"] == pytest.approx(2.0)
    assert out["steady_state_steps_unsaturated"] == 2
    # the current at the cooling limit for one tick of step 0's window: only step 2 is left
    current[np.searchsorted(t, 7.0)] = -1.2
    out = steady_state_unsaturated(t, e, current, 10.0, 3, 5.0, -1.2, 1.2)
    assert out["steady_state_error_unsaturated_max_um"] == pytest.approx(0.2)
    # every window at a limit: no figure
    out = steady_state_unsaturated(t, e, np.full_like(t, 1.2), 10.0, 3, 5.0, -1.2, 1.2)
    assert out == {"steady_state_error_unsaturated_max_um": None,
                   "steady_state_steps_unsaturated": 0.0}
