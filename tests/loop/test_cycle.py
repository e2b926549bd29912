"""The control cycle: exact tick times, every safety trip, every exit path safe."""

from __future__ import annotations

import errno
import os
import threading
import time

import pytest

from vo2rig.clock import WallClock
from vo2rig.drivers.base import DriverError
from vo2rig.drivers.faults import Injection
from vo2rig.loop import safety as sf
from vo2rig.loop.config import SafetyConfig, SchedulerConfig
from vo2rig.loop.cycle import FAULTED, IDLE, RUNNING, ActiveRun, Request
from vo2rig.sensing.channels import rtd_resistance

from _loop_helpers import RIG, ConstantProgram, TestPI, harness


def test_virtual_clock_ticks_are_exact() -> None:
    h = harness()
    h.start(ConstantProgram(duration_s=10.0))
    h.runner.run(max_ticks=60)
    assert [r["t_s"] for r in h.records] == [k * 0.125 for k in range(60)]
    assert all(r["lateness_s"] == 0.0 for r in h.records)
    assert h.driver.inner.rig.t_s == pytest.approx(59 * 0.125)


@pytest.mark.wallclock
def test_wall_clock_period_is_accurate_and_does_not_drift() -> None:
    h = harness(clock=None)
    clock = WallClock()
    h.runner.scheduler.clock = clock
    h.driver.inner.clock = clock
    h.driver.inner.rig.reset(clock.now())
    stamps: list[float] = []
    h.cycle.listeners.append(lambda rec: stamps.append(time.monotonic()))
    h.runner.run(max_ticks=24)  # 3 s
    periods = [b - a for a, b in zip(stamps, stamps[1:], strict=False)]
    assert sum(periods) / len(periods) == pytest.approx(0.125, abs=0.005)
    # absolute deadlines: the last tick is late by one wake-up, not by accumulated error
    assert stamps[-1] - stamps[0] == pytest.approx(23 * 0.125, abs=0.05)


def test_completed_run_returns_to_idle_with_zero_current() -> None:
    h = harness()
    h.start(ConstantProgram(duration_s=5.0))
    h.runner.run(max_ticks=80)
    assert h.outcomes == [("completed", None)]
    assert h.cycle.state == IDLE
    assert h.driver.writes[-1] == 0.0
    assert h.driver.inner.rig.thermal.current_A == 0.0


def _at_tick(h, k: int, kind: str) -> None:
    """Submit a request from inside the loop at tick k, as another thread would."""
    h.cycle.listeners.append(lambda rec: rec.k == k and h.cycle.submit(Request(kind)))


def test_stop_ramps_to_zero_within_the_slew_limit() -> None:
    h = harness()
    h.start(ConstantProgram(reference_value=40.0, duration_s=600.0))
    _at_tick(h, 400, "stop")
    h.runner.run(until=lambda c: c.state == IDLE and c.rec.k > 400, max_ticks=1000)
    assert h.outcomes[-1][0] == "stopped"
    at_stop = [r["current_cmd_A"] for r in h.records if r["k"] >= 400]
    assert at_stop[0] < -0.3
    steps = [abs(b - a) for a, b in zip(at_stop, at_stop[1:], strict=False)]
    assert max(steps) <= SafetyConfig().slew_limit_A_per_s * 0.125 + 1e-12
    assert at_stop[-1] == 0.0
    assert len(at_stop) > 2  # it ramped over several ticks, not at once


def test_abort_zeroes_the_current_at_once() -> None:
    h = harness()
    h.start(ConstantProgram(reference_value=40.0, duration_s=600.0))
    _at_tick(h, 200, "abort")
    h.runner.run(until=lambda c: c.state == IDLE and c.rec.k > 200, max_ticks=400)
    assert h.outcomes[-1][0] == "aborted"
    assert h.records[-1]["k"] == 200 and h.records[-1]["current_cmd_A"] < -0.3
    assert h.driver.writes[201] == 0.0  # safe() at the start of tick 201, before anything else
    assert h.driver.inner.rig.thermal.current_A == 0.0


@pytest.mark.parametrize(
    ("injection", "code"),
    [
        (Injection("nan", at_read=50), sf.SENSOR_NAN),
        (Injection("open", at_read=50), sf.FILM_OPEN),
        (Injection("short", at_read=50), sf.FILM_SHORT),
        (Injection("drop", at_read=50), sf.DRIVER),
        (Injection("error", at_read=50), sf.DRIVER),
        (Injection("disconnect", at_read=50), sf.DRIVER),
        (Injection("watchdog", at_read=50), sf.BOARD_WATCHDOG),
        (Injection("hot", at_read=50, value=rtd_resistance(RIG.channels.rtd, 95.0)),
         sf.OVER_TEMPERATURE),
        (Injection("hot", at_read=50, value=rtd_resistance(RIG.channels.rtd, 2.0)),
         sf.UNDER_TEMPERATURE),
        (Injection("stuck", at_read=50, reads=100), sf.SENSOR_STUCK),
    ],
)
def test_every_fault_trips_to_zero_current_in_the_same_tick(injection: Injection,
                                                             code: str) -> None:
    h = harness([injection])
    h.start(ConstantProgram(reference_value=40.0, duration_s=600.0))
    h.runner.run(until=lambda c: c.state == FAULTED, max_ticks=400)
    assert h.cycle.state == FAULTED
    assert h.cycle.fault is not None and h.cycle.fault.code == code
    assert h.outcomes[-1][0] == "faulted" and h.outcomes[-1][1].code == code
    trip = h.records[-1]
    assert trip["flags"] & 4 and trip["current_cmd_A"] == 0.0
    # nothing but zero was written from the faulting tick on, and the source is at zero
    assert h.driver.writes[-1] == 0.0
    assert h.driver.inner.rig.thermal.current_A == 0.0
    if injection.kind != "stuck":
        assert trip["k"] == injection.at_read  # same tick as the bad read
    assert any(e == "fault" and kw["code"] == code for e, kw in h.events)


def test_sensing_fault_from_the_estimator_trips() -> None:
    h = harness()
    h.estimator.fail_at = 30
    h.start()
    h.runner.run(until=lambda c: c.state == FAULTED, max_ticks=100)
    assert h.cycle.fault.code == sf.SENSING
    assert h.records[-1]["k"] == 29
    assert h.driver.inner.rig.thermal.current_A == 0.0


def test_deflection_out_of_range_trips() -> None:
    h = harness(safety=SafetyConfig(deflection_max_um=20.0))
    h.start(ConstantProgram(reference_value=30.0, duration_s=600.0))
    h.runner.run(until=lambda c: c.state == FAULTED, max_ticks=4000)
    assert h.cycle.fault.code == sf.DEFLECTION_RANGE
    assert h.driver.inner.rig.thermal.current_A == 0.0


def test_consecutive_overruns_trip_the_scheduler_fault() -> None:
    h = harness([Injection("delay", at_read=20, reads=10, delay_s=0.3)],
                sched=SchedulerConfig(max_consecutive_overruns=3, freeze_gc=False))
    h.start()
    h.runner.run(until=lambda c: c.state == FAULTED, max_ticks=100)
    assert h.cycle.fault.code == sf.SCHEDULER
    assert h.runner.scheduler.stats.overruns >= 3
    assert h.driver.inner.rig.thermal.current_A == 0.0
    # the record says why it stopped driving: a row for the tripping tick, at zero current
    trip, before = h.records[-1], h.records[-2]
    assert trip["flags"] == 4 and trip["current_cmd_A"] == trip["controller_A"] == 0.0
    assert trip["state"] == FAULTED and trip["k"] == before["k"]  # the same tick, after its row
    assert before["current_cmd_A"] != 0.0 and not before["flags"] & 4
    assert h.outcomes[-1][1].code == sf.SCHEDULER


def test_the_tripped_flag_marks_the_tick_that_tripped_not_the_latched_ones() -> None:
    # over temperature for good: every later tick fails the check again, latched
    h = harness([Injection("hot", at_read=30, reads=10**6,
                           value=rtd_resistance(RIG.channels.rtd, 95.0))])
    rows: list[tuple[int, int, str]] = []
    h.cycle.listeners.append(lambda rec: rows.append((rec.k, rec.flags, rec.state)))
    h.start()
    h.runner.run(max_ticks=40)
    assert h.cycle.state == FAULTED and h.cycle.fault.code == sf.OVER_TEMPERATURE
    assert [k for k, flags, _ in rows if flags & 4] == [30]
    assert all(state == FAULTED for k, _, state in rows if k >= 30)


def test_a_failed_write_records_the_ticks_io_time_with_its_row() -> None:
    h = harness()
    recorded: list[float] = []
    slow = 0.02
    real_write = h.driver.write

    def write(current_A: float) -> None:
        if h.cycle.rec.k == 10:
            time.sleep(slow)
            raise DriverError("port gone")
        real_write(current_A)

    h.driver.write = write  # type: ignore[method-assign]
    run = ActiveRun(program=ConstantProgram(duration_s=60.0), law=TestPI(),
                    record=lambda rec: recorded.append(rec.io_s), name="test")
    h.cycle.submit(Request("start", run))
    h.runner.run(until=lambda c: c.state == FAULTED, max_ticks=20)
    assert h.cycle.fault.code == sf.DRIVER and h.cycle.rec.k == 10
    assert recorded[-1] >= slow and recorded[-1] == h.cycle.rec.io_s  # the row's and returned


def test_single_overrun_skips_whole_periods_without_faulting() -> None:
    h = harness([Injection("delay", at_read=20, reads=1, delay_s=0.3)])
    h.start()
    h.runner.run(max_ticks=40)
    ks = [r["k"] for r in h.records]
    assert 21 not in ks and 22 not in ks and 23 in ks  # 0.3 s late: two periods skipped
    assert h.runner.scheduler.stats.overruns == 2
    assert h.cycle.state == RUNNING


def test_fault_latches_until_reset() -> None:
    h = harness([Injection("drop", at_read=5)])
    h.start()
    h.runner.run(max_ticks=20)
    assert h.cycle.state == FAULTED
    refused = h.cycle.submit(Request("start", None))
    h.runner.run(max_ticks=1)
    assert refused.error and "faulted" in refused.error
    assert h.cycle.state == FAULTED
    h.cycle.submit(Request("reset"))
    h.runner.run(max_ticks=1)
    assert h.cycle.state == IDLE
    h.start()
    h.runner.run(max_ticks=5)
    assert h.cycle.state == RUNNING


def test_second_start_is_refused_while_running() -> None:
    h = harness()
    h.start()
    h.runner.run(max_ticks=2)
    h.start()
    second = h.cycle._requests[-1]
    h.runner.run(max_ticks=1)
    assert second.error == "an experiment is already running"


def test_exception_in_the_law_leaves_zero_current_and_propagates() -> None:
    h = harness()
    law = TestPI()
    law.raise_at = 40
    h.start(ConstantProgram(reference_value=40.0), law=law)
    with pytest.raises(RuntimeError, match="law blew up"):
        h.runner.run(max_ticks=100)
    assert h.cycle.fault.code == sf.EXCEPTION
    assert h.outcomes[-1][0] == "faulted"
    assert h.driver.inner.rig.thermal.current_A == 0.0


def test_keyboard_interrupt_leaves_zero_current() -> None:
    h = harness()
    h.start(ConstantProgram(reference_value=40.0))

    def interrupt(rec) -> None:
        if rec.k == 100:
            raise KeyboardInterrupt

    h.cycle.listeners.append(interrupt)
    with pytest.raises(KeyboardInterrupt):
        h.runner.run(max_ticks=200)
    assert h.driver.inner.rig.thermal.current_A == 0.0


@pytest.mark.wallclock
def test_shutdown_event_from_another_thread_ends_the_loop_safely() -> None:
    h = harness()
    clock = WallClock()
    h.runner.scheduler.clock = clock
    h.driver.inner.clock = clock
    h.driver.inner.rig.reset(clock.now())
    h.start(ConstantProgram(reference_value=40.0))
    threading.Timer(0.5, h.runner.shutdown.set).start()
    h.runner.run(max_ticks=100)
    assert h.runner.ticks < 20
    assert h.driver.writes[-1] == 0.0


def test_idle_loop_keeps_safety_live() -> None:
    """An over-temperature with no experiment running still trips."""
    h = harness([Injection("hot", at_read=10, value=rtd_resistance(RIG.channels.rtd, 99.0))])
    h.runner.run(max_ticks=20)
    assert h.cycle.state == FAULTED and h.cycle.fault.code == sf.OVER_TEMPERATURE


@pytest.mark.slow
def test_constant_reference_is_tracked_on_the_sim_rig() -> None:
    h = harness()
    h.start(ConstantProgram(reference_value=35.0, duration_s=10_000.0))
    h.runner.run(max_ticks=8 * 400)
    tail = h.records[-8 * 30:]
    err = [r["reference"] - r["deflection_self_um"] for r in tail]
    assert max(abs(e) for e in err) < 1.0


def test_reset_reopens_the_driver_so_a_board_watchdog_trip_clears() -> None:
    h = harness([Injection("watchdog", at_read=10)])
    h.runner.run(max_ticks=12)
    assert h.cycle.fault.code == sf.BOARD_WATCHDOG
    temperature = h.driver.inner.rig.temperature_C
    opens = h.driver.opens
    h.cycle.submit(Request("reset"))
    h.runner.run(max_ticks=3)
    assert h.cycle.state == IDLE and h.driver.opens == opens + 1
    assert h.driver.inner.rig.temperature_C == pytest.approx(temperature, abs=0.05)  # no restart


def test_reset_refused_when_the_driver_cannot_open() -> None:
    h = harness([Injection("drop", at_read=5)])
    h.runner.run(max_ticks=8)

    def broken() -> None:
        raise DriverError("port gone")

    h.driver.open = broken  # type: ignore[method-assign]
    req = h.cycle.submit(Request("reset"))
    h.runner.run(max_ticks=1)
    assert h.cycle.state == FAULTED and "does not open" in req.error


@pytest.mark.parametrize("err", [errno.ENOSPC, errno.EIO, errno.EDQUOT])
def test_record_io_error_trips_to_zero_current_in_the_same_tick(err: int) -> None:
    h = harness()
    failed_at: list[int] = []

    def record(rec) -> None:
        if rec.k >= 40:
            failed_at.append(rec.k)
            raise OSError(err, os.strerror(err))
        h._record(rec)

    run = ActiveRun(program=ConstantProgram(reference_value=40.0, duration_s=600.0),
                    law=TestPI(), record=record,
                    finish=lambda o, f: h.outcomes.append((o, f)), name="test")
    h.cycle.submit(Request("start", run))
    h.runner.run(until=lambda c: c.state == FAULTED, max_ticks=400)
    assert h.cycle.state == FAULTED
    assert h.cycle.fault is not None and h.cycle.fault.code == sf.RECORD_IO
    assert os.strerror(err) in h.cycle.fault.message
    assert h.outcomes == [("faulted", h.cycle.fault)]
    assert failed_at == [40]  # the refused row ended the run: no second attempt
    # the tick whose row was refused is the tick that zeroed the current
    assert h.cycle.rec.k == 40 and h.runner.ticks == 41
    assert h.records[-1]["current_cmd_A"] != 0.0  # it was driving current before
    assert h.driver.writes[-1] == 0.0
    assert h.driver.inner.rig.thermal.current_A == 0.0
    assert h.cycle.rec.current_cmd_A == 0.0 and h.cycle.rec.flags & 4
    # the loop goes on (idle, interlocks live) instead of crashing
    h.runner.run(max_ticks=20)
    assert h.cycle.state == FAULTED and h.driver.writes[-1] == 0.0
