"""Preisach hysteresis: minor loops, return-point memory, wiping-out, smoothness."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vo2rig.plant.config import FilmConfig
from vo2rig.plant.film import VO2Film, _table
from vo2rig.plant.preisach import PreisachOperator

from _hypothesis_budget import examples

CFG = FilmConfig()


def _op() -> PreisachOperator:
    return PreisachOperator(_table(CFG.structural, CFG.grid_min_C, CFG.grid_max_C,
                                   CFG.grid_step_C))


def _drive(op: PreisachOperator, path: list[float], step: float = 0.1) -> float:
    """Move the input along piecewise-linear `path` in small steps; return the final output."""
    u = op.stack[-1]
    for target in path:
        n = max(1, int(abs(target - u) / step))
        for k in range(1, n + 1):
            op.update(u + (target - u) * k / n)
        u = target
    return op.output()


def test_saturation_limits() -> None:
    op = _op()
    op.reset(20.0)
    assert op.output() < 1e-9
    assert _drive(op, [110.0]) > 1 - 1e-9


def test_minor_loop_closes_return_point_memory() -> None:
    op = _op()
    op.reset(20.0)
    at_peak = _drive(op, [70.0])
    _drive(op, [62.0])
    back = _drive(op, [70.0])
    assert abs(back - at_peak) < 1e-12
    assert op.stack == [70.0]  # the minor loop was wiped from memory


def test_wiping_out_erases_smaller_extrema() -> None:
    op = _op()
    op.reset(20.0)
    _drive(op, [72.0, 60.0, 68.0, 64.0])
    assert len(op.stack) == 4
    _drive(op, [75.0])  # above both maxima: the whole history is wiped
    assert op.stack == [75.0]
    reference = _op()
    reference.reset(20.0)
    assert abs(_drive(reference, [75.0]) - op.output()) < 1e-12


def test_heating_and_cooling_branches_differ() -> None:
    op = _op()
    op.reset(20.0)
    up = _drive(op, [65.5])
    _drive(op, [90.0])
    down = _drive(op, [65.5])
    assert down - up > 0.3  # a wide loop at the centre of the transition


def test_output_is_smooth_no_relay_steps() -> None:
    film = VO2Film(CFG, 20.0)
    prev = film.deflection_um
    worst = 0.0
    t = 20.0
    while t < 85.0:
        t += 0.01
        film.set_temperature(t)
        y = film.deflection_um
        worst = max(worst, abs(y - prev))
        prev = y
    # steepest slope ~9 um/C -> ~0.09 um per 0.01 C; a relay grid would jump further
    assert worst < 0.1


@pytest.mark.slow
@settings(max_examples=examples(200), deadline=None)
@given(st.lists(st.floats(min_value=10.0, max_value=110.0), min_size=1, max_size=30))
def test_invariants_for_any_input_history(path: list[float]) -> None:
    op = _op()
    op.reset(20.0)
    for u in path:
        op.update(u)
        y = op.output()
        assert -1e-12 <= y <= 1 + 1e-12
        st_ = op.stack
        maxima, minima = st_[0::2], st_[1::2]
        # memory holds alternating, nested dominant extrema
        assert all(a > b for a, b in zip(maxima, maxima[1:], strict=False))
        assert all(a < b for a, b in zip(minima, minima[1:], strict=False))
        assert st_[-1] == min(max(u, op.table.lo), op.table.hi)


@pytest.mark.slow
@settings(max_examples=examples(100), deadline=None)
@given(st.lists(st.floats(min_value=30.0, max_value=100.0), min_size=1, max_size=10),
       st.floats(min_value=0.05, max_value=1.0))
def test_rate_independence_and_return_point(path: list[float], frac: float) -> None:
    """Output depends on the extrema visited, not on how finely the path is sampled."""
    coarse, fine = _op(), _op()
    coarse.reset(20.0)
    fine.reset(20.0)
    for u in path:
        coarse.update(u)
    _drive(fine, path, step=0.05)
    assert abs(coarse.output() - fine.output()) < 1e-9
    # return-point memory: a detour that reverses the present direction, stays inside the
    # enclosing extremum and comes back restores the output exactly
    stack = coarse.stack
    u = stack[-1]
    bound = stack[-2] if len(stack) >= 2 else coarse.table.lo
    before = coarse.output()
    coarse.update(u + frac * (bound - u))
    coarse.update(u)
    assert abs(coarse.output() - before) < 1e-9


@pytest.mark.slow
@settings(max_examples=examples(100), deadline=None)
@given(st.floats(min_value=20.0, max_value=85.0), st.floats(min_value=20.0, max_value=85.0))
def test_monotone_along_monotone_input(a: float, b: float) -> None:
    op = _op()
    op.reset(20.0)
    _drive(op, [90.0, 20.0])
    lo, hi = sorted((a, b))
    op.update(lo)
    y0 = op.output()
    op.update(hi)
    assert op.output() >= y0 - 1e-12
