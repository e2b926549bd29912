"""The simulated rig's fast paths give the plain computation's numbers exactly.

(`_plant_reference`: every internal step into the film, the static map every step, the
Preisach output summed over the whole memory.) Compared with `==` on floats and lists: the
film's memory, the temperature and every reading after every tick.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vo2rig.config.rig import load_config
from vo2rig.plant.config import FilmConfig
from vo2rig.plant.film import _table
from vo2rig.plant.preisach import PreisachOperator
from vo2rig.plant.rig import SimRig
from vo2rig.sensing.raw import RawSample

from _hypothesis_budget import examples
from _plant_reference import advance_to, output

RIG = load_config(Path(__file__).resolve().parents[2] / "config" / "rig.yaml").rig
FILM = FilmConfig()
TABLE = _table(FILM.structural, FILM.grid_min_C, FILM.grid_max_C, FILM.grid_step_C)


@settings(max_examples=examples(60), deadline=None)
@given(st.floats(0.0, 100.0),
       st.lists(st.tuples(st.floats(-30.0, 130.0), st.sampled_from([0.0, -2.5, 1.0])),
                min_size=1, max_size=60))
def test_preisach_output_equals_the_whole_sum(start: float,
                                              path: list[tuple[float, float]]) -> None:
    op = PreisachOperator(TABLE)
    op.reset(start)
    for u, shift in path:
        op.update(u)
        # twice, and with another shift between: the kept partial sums must not go stale
        assert op.output(shift) == output(op, shift)
        assert op.output() == output(op)
        assert op.output(shift) == output(op, shift)


def _rigs(dead_steps: int, reversed_wiring: bool) -> tuple[SimRig, SimRig]:
    thermal = dataclasses.replace(RIG.plant.thermal, reversed_wiring=reversed_wiring,
                                  dead_time_s=dead_steps * RIG.plant.thermal.internal_step_s)
    plant = dataclasses.replace(RIG.plant, thermal=thermal)
    return SimRig(plant, RIG.channels, seed=5), SimRig(plant, RIG.channels, seed=5)


def _same(fast: SimRig, ref: SimRig) -> None:
    assert fast.thermal.temperature_C == ref.thermal.temperature_C
    assert fast.t_s == ref.t_s
    for a, b in ((fast.film.structural, ref.film.structural),
                 (fast.film.electronic, ref.film.electronic)):
        assert a.stack == b.stack
        assert a.output() == output(b)
    sa, sb = fast.sample(RawSample()), ref.sample(RawSample())
    assert (sa.film_V, sa.psd_V, sa.rtd_ohm, sa.current_A, sa.flags) == (
        sb.film_V, sb.psd_V, sb.rtd_ohm, sb.current_A, sb.flags)


@settings(max_examples=examples(25), deadline=None)
@given(st.integers(0, 40), st.booleans(), st.floats(15.0, 90.0),
       st.lists(st.tuples(st.floats(-1.3, 1.3), st.integers(0, 20)), min_size=1,
                max_size=40))
def test_rig_feeds_its_film_as_every_step_would(dead_steps: int, reversed_wiring: bool,
                                                start_C: float,
                                                program: list[tuple[float, int]]) -> None:
    """Any dead time (also not a whole number of ticks: the temperature then turns inside a
    tick), either wiring, currents held for a varying number of internal steps."""
    fast, ref = _rigs(dead_steps, reversed_wiring)
    fast.reset(0.0, start_C)
    ref.reset(0.0, start_C)
    t = 0.0
    for current, steps in program:
        fast.set_current(current)
        ref.set_current(current)
        t += steps * fast.step_s
        fast.advance_to(t)
        advance_to(ref, t)
        _same(fast, ref)


@pytest.mark.slow
def test_rig_through_a_full_cycle_of_ticks() -> None:
    """8 Hz ticks (8 internal steps each) heating into the transition and cooling back with
    reversals on the way: the film's memory grows and is wiped, as it is step by step."""
    fast, ref = _rigs(24, False)
    fast.reset(0.0, 25.0)
    ref.reset(0.0, 25.0)
    currents = [-0.9] * 600 + [0.3] * 200 + [-0.5] * 150 + [0.6] * 300 + [-0.7] * 100
    longest = 0
    for k, current in enumerate(currents):
        fast.set_current(current)
        ref.set_current(current)
        fast.advance_to((k + 1) * 0.125)
        advance_to(ref, (k + 1) * 0.125)
        _same(fast, ref)
        longest = max(longest, len(fast.film.structural.stack))
    assert longest >= 4  # minor loops were held in memory
