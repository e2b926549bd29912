"""The stuck-channel check: a frozen ADC or a dead link trips, a quantised steady channel not."""

from __future__ import annotations

import dataclasses
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vo2rig.drivers.faults import Injection
from vo2rig.loop import safety as sf
from vo2rig.loop.config import SafetyConfig
from vo2rig.loop.cycle import FAULTED
from vo2rig.loop.safety import SampleView, Stuck

from _loop_helpers import ConstantProgram, harness

PERIOD = 0.125


def _view(t: float, film: float, psd: float, rtd: float, current: float,
          temperature: float = 40.0) -> SampleView:
    s = SampleView()
    s.t_s, s.film_V, s.psd_V, s.rtd_ohm, s.current_A = t, film, psd, rtd, current
    s.temperature_C = temperature
    return s


@settings(max_examples=10, deadline=None)
@given(code=st.integers(-30000, 30000), ticks=st.integers(41, 800),
       current=st.floats(-1.2, 1.2), wobble=st.floats(0.0, 0.099),
       seed=st.integers(0, 2**16))
def test_a_quantised_channel_repeating_at_a_steady_state_does_not_trip(
        code: int, ticks: int, current: float, wobble: float, seed: int) -> None:
    # the film code stays put for minutes (noise below its LSB); the other channels have
    # noise of their own; the current wobbles by less than stuck_current_A (0.1 A)
    import random

    rnd = random.Random(seed)
    check = Stuck(SafetyConfig())
    for k in range(ticks):
        i = current + rnd.uniform(-wobble, wobble) / 2
        msg = check.test(_view(k * PERIOD, code * 125e-6, rnd.gauss(0.0, 0.01),
                               rnd.gauss(125.0, 0.005), i))
        assert msg is None, (k, msg)


@settings(max_examples=25, deadline=None)
@given(start=st.integers(0, 200), stuck_ticks=st.integers(1, 160))
def test_every_channel_frozen_together_trips_after_stuck_s(start: int, stuck_ticks: int) -> None:
    stuck_s = stuck_ticks * PERIOD
    check = Stuck(SafetyConfig(stuck_s=max(stuck_s, 0.1)))
    frozen_at = None
    for k in range(start + int(stuck_s / PERIOD) + 2):
        t = k * PERIOD
        if k < start:
            view = _view(t, 0.5 + k * 1e-3, k * 1e-2, 100.0 + k * 1e-3, 0.0)
        else:
            view = _view(t, 0.5 + start * 1e-3, start * 1e-2, 100.0 + start * 1e-3, 0.0)
        msg = check.test(view)
        if msg is not None:
            frozen_at = t
            assert "every raw channel" in msg and "dead link" in msg
            break
    # the first repeat is at tick start + 1; stuck once stuck_s has passed since tick start
    assert frozen_at == (start + stuck_ticks) * PERIOD


@settings(max_examples=25, deadline=None)
@given(move_after=st.integers(0, 400), step=st.floats(0.101, 1.2),
       sign=st.sampled_from([-1.0, 1.0]))
def test_one_frozen_channel_trips_stuck_s_after_the_current_moved(
        move_after: int, step: float, sign: float) -> None:
    check = Stuck(SafetyConfig())
    i0 = 0.0 if sign > 0 else 0.05
    move_k = 1 + move_after
    tripped = None
    for k in range(move_k + 60):
        i = i0 if k < move_k else i0 + sign * step
        msg = check.test(_view(k * PERIOD, 0.9635, k * 1e-3, 100.0 + k * 1e-3, i))
        if msg is not None:
            tripped = k
            assert msg.startswith("film voltage stuck at 0.9635")
            break
    assert tripped == move_k + 40  # 5 s = 40 ticks after the current left its value


def test_a_moved_channel_restarts_its_evidence() -> None:
    check = Stuck(SafetyConfig())
    for k in range(200):
        # the current moves by 0.5 A at tick 10; the film changes code every 39 ticks
        film = 0.9 + (k // 39) * 125e-6
        assert check.test(_view(k * PERIOD, film, k * 1e-3, 100.0 + k, 0.5 * (k >= 10))) is None


def test_the_fault_injectors_stuck_link_trips_in_the_loop() -> None:
    h = harness([Injection("stuck", at_read=50, reads=100)])
    h.start(ConstantProgram(reference_value=40.0, duration_s=600.0))
    h.runner.run(until=lambda c: c.state == FAULTED, max_ticks=400)
    assert h.cycle.fault is not None and h.cycle.fault.code == sf.SENSOR_STUCK
    assert "every raw channel" in h.cycle.fault.message
    # frozen from read 50 (it repeats read 49): stuck 5 s after read 49
    assert h.records[-1]["k"] == 49 + 40
    assert h.records[-1]["current_cmd_A"] == 0.0 and h.driver.inner.rig.thermal.current_A == 0.0


def test_a_frozen_film_adc_trips_once_the_loop_moves_the_current() -> None:
    # one converter frozen on a live link: the loop's integral action drives the current
    # away (the self-sensed deflection no longer answers), which the plant must follow
    h = harness([Injection("stuck-film", at_read=50, reads=10_000)])
    h.start(ConstantProgram(reference_value=40.0, duration_s=600.0))
    h.runner.run(until=lambda c: c.state == FAULTED, max_ticks=2000)
    assert h.cycle.fault is not None and h.cycle.fault.code == sf.SENSOR_STUCK
    assert h.cycle.fault.message.startswith("film voltage stuck at")
    assert h.records[-1]["current_cmd_A"] == 0.0 and h.driver.inner.rig.thermal.current_A == 0.0
    assert h.driver.writes[-1] == 0.0


@pytest.mark.slow  # 1780 ticks of the simulated rig
def test_a_quiet_quantised_film_does_not_trip_idle_or_running() -> None:
    # the simulated 16-bit film ADC (125 uV LSB) without noise: idle at ambient its code
    # repeats for as long as it stays idle, while the PSD and the RTD keep their noise
    h = harness()
    rig = h.driver.inner.rig
    rig.plant = dataclasses.replace(rig.plant, noise=dataclasses.replace(rig.plant.noise,
                                                                         film_V=0.0))
    longest = run = 0
    last = math.nan

    def watch(rec) -> None:  # type: ignore[no-untyped-def]
        nonlocal longest, run, last
        v = h.cycle.sample.film_V
        run = run + 1 if v == last else 0
        last = v
        longest = max(longest, run)

    h.cycle.listeners.append(watch)
    h.runner.run(max_ticks=480)  # 60 s idle
    assert h.cycle.fault is None and longest >= 479  # the old rule tripped after 5 s
    h.start(ConstantProgram(reference_value=40.0, duration_s=150.0))
    h.runner.run(max_ticks=1300)
    assert h.outcomes == [("completed", None)] and h.cycle.fault is None
