"""Branch splitting, direction segments and averaging on the log10 R grid, with noise."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vo2rig.sensing.branches import (
    CalibrationError,
    Recording,
    bin_branch,
    direction_segments,
    grid_edges,
    moving_average,
    split_branches,
)

from _hypothesis_budget import examples
from _sensing_synth import MINOR, program


def test_split_at_top_of_noisy_cycle() -> None:
    temps = program((20, 85, 20), 0.1)
    noisy = temps + np.random.default_rng(0).normal(0, 0.3, len(temps))
    heat, cool = split_branches(noisy)
    top = int(np.argmax(temps))
    assert abs(heat.stop - 1 - top) <= 10
    assert heat.stop - 1 == cool.start
    assert cool.stop == len(temps)


def test_split_in_middle_of_hold_at_top() -> None:
    temps = np.concatenate([program((20, 85), 0.1), np.full(800, 85.0), program((85, 20), 0.1)])
    heat, cool = split_branches(temps)
    hold_start = len(program((20, 85), 0.1))
    assert hold_start + 300 < heat.stop < hold_start + 500


@pytest.mark.parametrize("temps", [np.full(500, 40.0), program((20, 25, 20), 0.1),
                                   program((20, 85), 0.1)])
def test_split_rejects_a_recording_that_is_no_cycle(temps: np.ndarray) -> None:
    with pytest.raises(CalibrationError, match="not a heating-cooling cycle"):
        split_branches(temps)


def test_direction_segments_follow_the_program_through_noise() -> None:
    temps = program(MINOR, 0.1)
    noisy = temps + np.random.default_rng(1).normal(0, 0.05, len(temps))
    segs = direction_segments(noisy)
    assert [d for _, _, d in segs] == [1, -1, 1, -1, 1, -1]
    tops = [temps[stop - 1] for _, stop, _ in segs]
    assert np.allclose(tops, MINOR[1:], atol=0.3)


def test_binned_branches_recover_both_curves_through_noise() -> None:
    # Two known, offset branches of deflection against x = log10 R.
    rng = np.random.default_rng(2)
    up = np.linspace(5.4, 3.2, 6000)  # heating: R falls
    down = up[::-1]
    heating = 35.0 * (1 - np.tanh((up - 4.3) / 0.4)) + 0.5
    cooling = 35.0 * (1 - np.tanh((down - 4.3) / 0.4)) - 0.5
    x = np.concatenate([up, down]) + rng.normal(0, 4.3e-4, 12000)  # 0.1 % in R
    d = np.concatenate([heating, cooling]) + rng.normal(0, 0.1, 12000)
    t = np.concatenate([np.linspace(20, 85, 6000), np.linspace(85, 20, 6000)])
    edges = grid_edges(3.2, 5.4, 150)
    centres = 0.5 * (edges[1:] + edges[:-1])
    hb = bin_branch(x[:6000], d[:6000], t[:6000], edges)
    cb = bin_branch(x[6000:], d[6000:], t[6000:], edges)
    truth = 35.0 * (1 - np.tanh((centres - 4.3) / 0.4))
    inner = slice(3, -3)  # the outermost bins see the clipped ends of the noise
    assert np.max(np.abs(hb.deflection_um - (truth + 0.5))[inner]) < 0.1
    assert np.max(np.abs(cb.deflection_um - (truth - 0.5))[inner]) < 0.1
    avg = 0.5 * (hb.deflection_um + cb.deflection_um)
    assert np.max(np.abs(avg - truth)[inner]) < 0.07
    assert hb.counts.sum() == pytest.approx(6000, abs=20)


def test_recording_drops_invalid_rows_and_counts_them() -> None:
    n = 10
    rec = Recording(np.arange(n, dtype=float), np.full(n, 30.0),
                    np.array([1e4, np.nan, -1.0, 0.0, 1e4, 1e4, np.inf, 1e4, 1e4, 1e4]),
                    np.zeros(n))
    kept, dropped = rec.valid()
    assert dropped == 4 and len(kept) == 6


def test_recording_from_mapping_checks_lengths() -> None:
    with pytest.raises(CalibrationError, match="resistance_ohm has 3 samples"):
        Recording.from_any({"t_s": [0, 1], "temperature_C": [1, 2], "resistance_ohm": [1, 2, 3],
                            "deflection_um": [0, 0]})
    with pytest.raises(CalibrationError, match="missing column"):
        Recording.from_any({"t_s": [0, 1]})


@settings(max_examples=examples(50), deadline=None)
@given(st.lists(st.floats(-1e3, 1e3), min_size=1, max_size=60), st.integers(1, 15))
def test_moving_average_stays_within_the_data(values: list[float], n: int) -> None:
    y = np.array(values)
    m = moving_average(y, n)
    assert m.shape == y.shape
    assert np.all(m >= y.min() - 1e-9) and np.all(m <= y.max() + 1e-9)
