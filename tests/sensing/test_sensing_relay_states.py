"""`relay_states`, scanning per distinct threshold, equals the relay-by-relay definition
(`_sensing_reference`) exactly: the identified Preisach fit sees the same matrix."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from vo2rig.sensing.hysteresis import plane_relays, relay_states

from _hypothesis_budget import examples
from _sensing_reference import relay_states as reference

LATTICE = st.integers(30, 50).map(lambda k: k / 10.0)  # thresholds and inputs coincide often


@settings(max_examples=examples(80), deadline=None)
@given(st.lists(st.one_of(LATTICE, st.floats(2.9, 5.1)), min_size=1, max_size=60),
       st.lists(st.tuples(LATTICE, st.integers(0, 8)), max_size=25), st.integers(1, 7),
       st.booleans(), st.integers(1, 5))
def test_relay_states_equal_the_relay_by_relay_definition(
        x: list[float], relays: list[tuple[float, int]], chunk: int, decimate: bool,
        every: int) -> None:
    low = np.array([lo for lo, _ in relays])
    high = np.array([lo + w / 10.0 for lo, w in relays])  # w = 0: low == high
    xs = np.array(x)
    rows = np.arange(0, len(xs), every) if decimate else None
    got = relay_states(xs, low, high, 3.2, 4.8, rows, chunk=chunk)
    assert np.array_equal(got, reference(xs, low, high, 3.2, 4.8, rows))


def test_relay_states_of_the_plane_on_a_cycle() -> None:
    x = np.concatenate([np.linspace(5.1, 3.0, 300), np.linspace(3.0, 4.6, 200),
                        np.linspace(4.6, 3.4, 150), np.linspace(3.4, 5.1, 250)])
    low, high = plane_relays(3.0, 5.1, 12, x)
    rows = np.arange(0, len(x), 4)
    assert np.array_equal(relay_states(x, low, high, 3.0, 5.1, rows),
                          reference(x, low, high, 3.0, 5.1, rows))
