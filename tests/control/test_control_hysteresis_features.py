"""The hysteresis fit's features and the model's run along a recording, built per run of a
memory prefix, equal the sample-by-sample sums exactly (`_control_reference`), so the fitted
model and its error figures are the same to the last bit."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vo2rig.control.hysteresis import HysteresisModel, HysteresisParams, _features, run_model

from _control_reference import PlainModel, features
from _control_reference import run_model as reference_run_model
from _hypothesis_budget import examples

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


@pytest.mark.slow
def test_features_of_a_reversal_curve_cycle() -> None:
    """A major loop then descents from several reversals and rises back, decimated as the fit
    does: memories of up to five entries, the same values."""
    legs = [np.linspace(25, 85, 100), np.linspace(85, 30, 80)]
    for top in (75, 70, 65, 60):
        legs += [np.linspace(30, top, 50), np.linspace(top, 45, 40),
                 np.linspace(45, top - 5, 20), np.linspace(top - 5, 30, 30)]
    t = np.concatenate(legs)
    assert np.array_equal(_features(t, 43.0, 1.0, 35, 3), features(t, 43.0, 1.0, 35)[::3])


def _params(seed: int) -> HysteresisParams:
    rng = np.random.default_rng(seed)
    cells = int(rng.integers(1, 12))
    return HysteresisParams(
        grid_start_C=float(rng.uniform(35, 50)), grid_step_C=float(rng.choice([0.5, 1.0])),
        cells=cells, masses_um=tuple(rng.normal(0.05, 0.05, cells * (cells + 1) // 2)),
        table_start_C=float(rng.uniform(15, 30)), table_step_C=2.0,
        table_um=tuple(np.cumsum(rng.uniform(0, 3, int(rng.integers(2, 40))))))


@settings(max_examples=examples(60), deadline=None)
@given(st.integers(0, 10_000),
       st.lists(st.one_of(TEMPS, st.sampled_from([math.nan, math.inf, -5.0, 140.0])),
                max_size=80))
def test_run_model_equals_updating_sample_by_sample(seed: int, path: list[float]) -> None:
    """Also inputs beyond the table and the grid and not a number (the model holds)."""
    params = _params(seed)
    t = np.array(path)
    got, want = run_model(params, t), reference_run_model(params, t)
    assert got.shape == want.shape
    assert np.array_equal(got, want)


OPS = st.lists(st.tuples(st.sampled_from(["update", "trial", "reset", "inverse"]), TEMPS),
                min_size=1, max_size=60)


@settings(max_examples=examples(60), deadline=None)
@given(st.integers(0, 10_000), OPS)
def test_kept_partial_sums_give_the_whole_sum(seed: int,
                                              ops: list[tuple[str, float]]) -> None:
    """output, trial and inverse (which trials) with the kept running sums and the masked
    search: the numbers of the list memory summed whole and the plain search loop."""
    params = _params(seed)
    m, plain = HysteresisModel(params), PlainModel(params)
    for op, u in ops:
        if op == "reset":
            m.reset(u)
            plain.reset(u)
        elif op == "update":
            assert m.update(u) == plain.update(u)
        elif op == "trial":
            assert m.trial(u) == plain.trial(u)
        else:
            target = m.output() + (u - 50.0) / 10.0
            assert m.inverse(target) == plain.inverse(target)
        assert m.stack_entries == plain.stack
        assert m.output() == plain.output() == m.trial(m.input_C)  # (`inverse`'s output=)
        assert m.input_C == plain.input_C


@settings(max_examples=examples(12), deadline=None)
@given(st.lists(st.integers(0, 10_000), min_size=1, max_size=6), st.data())
def test_n_models_at_once_give_each_model_s_numbers(seeds: list[int],
                                                    data: st.DataObject) -> None:
    """`HysteresisModel.stack` of models with their own parameters, driven with an input
    per model (NaN among the updates: that model holds), gives per model what it gives alone, to
    the last bit: the padded memories (deep ones too: past the first depth of 16), the
    running sums, the per-model Everett tables and the masked inverse search."""
    models = [HysteresisModel(_params(s)) for s in seeds]
    many = HysteresisModel.stack([HysteresisModel(_params(s)) for s in seeds])
    n = len(seeds)
    # zig-zags that narrow build deep memories; the rest is drawn
    deep = [45.0 + (-1.0) ** k * (6.0 - 0.1 * k) for k in range(60)]
    steps = data.draw(st.lists(st.tuples(st.sampled_from(["update", "trial", "reset",
                                                          "inverse"]),
                                         st.lists(st.one_of(TEMPS, st.just(math.nan)),
                                                  min_size=n, max_size=n)),
                               min_size=1, max_size=30))
    steps = [("update", [t] * n) for t in deep] + steps
    for op, us in steps:
        u = np.array(us)
        if op == "reset":
            many.reset(u)
            for model, v in zip(models, us, strict=True):
                model.reset(v)
            continue
        if op == "update":
            got = many.update(u)
            want = [model.update(v) for model, v in zip(models, us, strict=True)]
        elif op == "trial":  # (a trial is of a number)
            u = np.nan_to_num(u, nan=50.0)
            got = many.trial(u)
            want = [model.trial(float(v)) for model, v in zip(models, u, strict=True)]
        else:
            target = many.output() + (np.nan_to_num(u, nan=50.0) - 50.0) / 10.0
            got = many.inverse(target)
            want = [model.inverse(float(t)) for model, t in zip(models, target, strict=True)]
        assert got.tolist() == want, op
        assert many.output().tolist() == [model.output() for model in models]
        assert many.input_C.tolist() == [model.input_C for model in models]
