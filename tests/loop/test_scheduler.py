"""Scheduler modes and the optional real-time measures."""

from __future__ import annotations

import os

import pytest

from vo2rig.clock import VirtualClock
from vo2rig.drivers.faults import Injection
from vo2rig.loop.realtime import apply_realtime
from vo2rig.loop.scheduler import Scheduler, SchedulerConfig, TimingStats

from loophelpers import ConstantProgram, harness


def test_driver_paced_mode_lets_the_blocking_read_set_the_pace() -> None:
    # every read blocks for one period, as a board streaming at 8 Hz would
    h = harness([Injection("delay", at_read=0, reads=10_000, delay_s=0.125)],
                sched=SchedulerConfig(pacing="driver", freeze_gc=False))
    h.start(ConstantProgram(duration_s=100.0))
    h.runner.run(max_ticks=40)
    assert h.runner.scheduler.stats.overruns == 0
    assert h.clock.now() == pytest.approx(40 * 0.125)
    assert h.cycle.state == "running"


def test_clock_paced_lateness_is_measured() -> None:
    clock = VirtualClock()
    s = Scheduler(clock, 0.125)
    s.start()
    k, deadline, lateness = s.wait()
    assert (k, deadline, lateness) == (0, 0.0, 0.0)
    clock.advance(0.01)  # the tick's work
    assert s.finish(lateness, 0.01) == 0
    k, deadline, _ = s.wait()
    assert (k, deadline) == (1, 0.125) and clock.now() == 0.125


def test_timing_summary_percentiles() -> None:
    stats = TimingStats(window=100)
    for i in range(100):
        stats.add(i * 1e-4, 1e-5)
    s = stats.summary()
    assert s["lateness_max_ms"] == pytest.approx(9.9)
    assert s["lateness_p50_ms"] == pytest.approx(4.95)
    assert s["compute_p99_ms"] == pytest.approx(0.01)


def test_realtime_without_permission_runs_normally_and_says_so(
        monkeypatch: pytest.MonkeyPatch) -> None:
    def denied(*args: object) -> None:
        raise PermissionError("Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", denied)
    report = apply_realtime(SchedulerConfig(realtime_priority=50, freeze_gc=False))
    assert report["sched_fifo"].startswith("not applied")


def test_realtime_gc_freeze_reported() -> None:
    import gc

    report = apply_realtime(SchedulerConfig(freeze_gc=True))
    assert report["gc"] == "frozen after start-up"
    gc.unfreeze()
