"""The hysteresis fit's features, built per run of a memory prefix, equal the sample-by-sample
sums exactly (`_control_reference`), so the fitted model is the same to the last bit."""

from __future__ import annotations

import numpy as np
from _control_reference import features
from _hypothesis_budget import examples
from hypothesis import given, settings
from hypothesis import strategies as st

from vo2rig.control.hysteresis import _features

# temperatures on a 0.25 C lattice as well: inputs on the cell edges and repeated extrema
TEMPS = st.one_of(st.floats(20.0, 95.0), st.integers(80, 380).map(lambda k: k / 4.0))


@settings(max_examples=examples(80), deadline=None)
@given(st.lists(TEMPS, min_size=1, max_size=80), st.sampled_from([30.0, 43.0, 50.5]),
       st.sampled_from([0.5, 1.0, 2.0]), st.integers(1, 14), st.integers(1, 9))
def test_features_equal_the_sample_by_sample_sums(path: list[float], lo: float, h: float,
                                                  n: int, step: int) -> None:
    t = np.array(path)
    got = _features(t, lo, h, n, step)
    want = features(t, lo, h, n)[::step]
    assert got.shape == want.shape
    assert np.array_equal(got, want)
    assert np.array_equal(np.signbit(got), np.signbit(want))


def test_features_of_a_reversal_curve_cycle() -> None:
    """A major loop then descents from several reversals and rises back, decimated as the fit
    does: memories of up to five entries, the same values."""
    legs = [np.linspace(25, 85, 100), np.linspace(85, 30, 80)]
    for top in (75, 70, 65, 60):
        legs += [np.linspace(30, top, 50), np.linspace(top, 45, 40),
                 np.linspace(45, top - 5, 20), np.linspace(top - 5, 30, 30)]
    t = np.concatenate(legs)
    assert np.array_equal(_features(t, 43.0, 1.0, 35, 3), features(t, 43.0, 1.0, 35)[::3])
