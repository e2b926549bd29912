"""The conformance suite (`vo2rig.drivers.conformance`) against every built-in driver.

`sim` on the virtual clock (bare, and inside the fault-injection wrapper, whose disconnect
is the broken link and whose output-off fault the hardware that stops driving); `serial`
against the emulated board over a pty (hil), its physics behind the fault injector too;
`nidaqmx` against the fake `nidaqmx` module (tests/drivers/test_nidaqmx.py runs it there).
A driver that breaks the contract is caught: each check fails on a deliberately bad one.
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from vo2rig.bridge.config import SerialDriverConfig
from vo2rig.bridge.emulator import PtyEmulator
from vo2rig.bridge.serial_driver import SerialDriver
from vo2rig.clock import VirtualClock, WallClock
from vo2rig.config.rig import load_config
from vo2rig.drivers import conformance
from vo2rig.drivers.base import Driver, DriverError, Health, RawSample
from vo2rig.drivers.faults import FaultInjectingDriver
from vo2rig.drivers.sim import SimDriver
from vo2rig.experiments.bench import make_driver

REPO = Path(__file__).resolve().parents[2]
RIG = load_config(REPO / "config" / "rig.yaml").rig
CHECKS = pytest.mark.parametrize("check", conformance.CHECKS, ids=conformance.check_id)


def sim_harness() -> conformance.Harness:
    clock = VirtualClock()
    return conformance.Harness(
        make=lambda: make_driver(RIG, clock), period_s=RIG.loop.period_s, wait=clock.advance,
        output_A=lambda d: d.rig.thermal.current_A)  # type: ignore[attr-defined]


@CHECKS
def test_sim_conforms(check: Callable[[conformance.Harness], None]) -> None:
    check(sim_harness())


@CHECKS
def test_sim_behind_the_fault_injector_conforms(
        check: Callable[[conformance.Harness], None]) -> None:
    clock = VirtualClock()

    def make() -> Driver:
        return FaultInjectingDriver(SimDriver(plant=RIG.plant, channels=RIG.channels,
                                              clock=clock), (), sleep=clock.advance)

    def unplug(d: Any) -> None:
        d.disconnected = True

    check(conformance.Harness(make=make, period_s=RIG.loop.period_s, wait=clock.advance,
                              output_A=lambda d: d.inner.rig.thermal.current_A,
                              break_link=unplug,
                              stop_output=lambda d: d.inject("output-off"),
                              restore_output=lambda d: d.clear()))


@pytest.fixture
def board(tmp_path: Path) -> Iterator[PtyEmulator]:
    """The emulated board on a pty, its physics the simulated rig on the wall clock (behind
    the fault injector: the Peltier circuit's faults)."""
    inner = FaultInjectingDriver(SimDriver(plant=RIG.plant, channels=RIG.channels,
                                           clock=WallClock()), ())
    emu = PtyEmulator(inner, tmp_path / "ttyVO2", seed=1, scan_reuse_s=0.0)
    emu.start_thread()
    try:
        yield emu
    finally:
        emu.close()


@pytest.mark.hil
@CHECKS
def test_serial_against_the_emulated_board_conforms(
        check: Callable[[conformance.Harness], None], board: PtyEmulator) -> None:
    options = SerialDriverConfig(port=str(board.link), reply_timeout_s=0.04)

    def mute(d: Driver) -> None:  # the board stops answering (a hung board, a cut cable)
        board.muted_until = time.monotonic() + 3600

    inner: Any = board.inner
    check(conformance.Harness(
        make=lambda: SerialDriver(options=options, channels=RIG.channels, clock=WallClock()),
        period_s=RIG.loop.period_s, wait=lambda s: time.sleep(0.01),
        output_A=lambda d: inner.inner.rig.thermal.current_A,
        break_link=mute, ride_through_reads=options.max_missed_ticks,
        stop_output=lambda d: inner.inject("output-off"), restore_output=lambda d: inner.clear()))


class _Careless:
    """A driver that breaks one part of the contract per flag (the suite must notice)."""

    def __init__(self, flaw: str) -> None:
        self.flaw = flaw
        self.current_A = 0.0  # what the hardware drives
        self.commanded_A = 0.0
        self.output = True
        self.sample = RawSample()
        self.reads = 0

    def open(self) -> None:
        self.current_A = 0.3 if self.flaw == "open" else 0.0

    def read(self) -> RawSample:
        self.reads += 1
        s = self.sample
        s.t_s, s.film_V, s.psd_V, s.rtd_ohm = float(self.reads), 1.0, 0.0, 110.0
        s.film_V = float("nan") if self.flaw == "nan" else 1.0
        s.current_A = self.commanded_A if self.flaw == "echo" else self.current_A
        if self.flaw == "slow":
            time.sleep(0.011)
        return s

    def write(self, current_A: float) -> None:
        if self.flaw != "nan-write" and current_A != current_A:
            raise DriverError("refused")
        if self.flaw == "inf" and abs(current_A) == float("inf"):
            return
        if abs(current_A) == float("inf"):
            raise DriverError("refused")
        self.commanded_A = current_A
        self.current_A = current_A if self.output else 0.0

    def safe(self) -> None:
        if self.flaw == "safe":
            raise OSError("port gone")
        if self.flaw != "safe-keeps":
            self.current_A = 0.0
        if self.flaw == "safe-latches":  # its output off for good: later writes drive nothing
            self.output = False

    def close(self) -> None:
        if self.flaw != "close":
            self.current_A = 0.0

    def health(self) -> Health:
        counters = {} if self.flaw == "counters" else {"reads": self.reads}
        return Health(ok=True, counters=counters)


@pytest.mark.parametrize(("flaw", "check", "message"), [
    ("open", conformance.open_leaves_zero_current, "after open(): the hardware side sees 0.3"),
    ("nan", conformance.read_returns_finite_samples, "non-finite or non-numeric fields: "
     "film_V=nan"),
    ("safe-keeps", conformance.write_is_reported_and_safe_zeroes_it, "after safe()"),
    ("safe-latches", conformance.write_after_safe_drives_again, "write(-0.05) after safe(): "
     "read() reports 0.0 A after 4 reads, expected -0.05"),
    ("echo", conformance.measured_current_is_measured, "read() reports -0.05 A, expected 0 "
     "(the command echoed is not a measurement)"),
    ("safe", conformance.safe_never_raises, "safe() before open() raised OSError: port gone"),
    ("close", conformance.close_is_idempotent_and_leaves_zero_current, "after close(): the "
     "hardware side sees -0.05"),
    ("nan-write", conformance.errors_are_driver_errors, "write(nan) was accepted"),
    ("counters", conformance.health_reports_counters, "counters {}"),
    ("slow", conformance.reads_fit_in_the_period, "longer than the loop period of 10 ms"),
])
def test_the_suite_catches_a_driver_that_breaks_the_contract(
        flaw: str, check: Callable[[conformance.Harness], None], message: str) -> None:
    h = conformance.Harness(make=lambda: _Careless(flaw), period_s=0.01,
                            output_A=lambda d: d.current_A,  # type: ignore[attr-defined]
                            stop_output=_stop)
    with pytest.raises(conformance.ConformanceError, match=re.escape(message)):
        check(h)


def _stop(d: Any) -> None:
    d.output = False
    d.current_A = 0.0


def test_a_driver_that_cannot_measure_reports_nan_and_passes() -> None:
    class Blind(_Careless):
        measures_current = False

        def read(self) -> RawSample:
            s = super().read()
            s.current_meas_A = float("nan")
            return s

    h = conformance.Harness(make=lambda: Blind(""), period_s=0.05,
                            output_A=lambda d: d.current_A,  # type: ignore[attr-defined]
                            stop_output=_stop)
    assert conformance.run_all(h) == {c.__name__: None for c in conformance.CHECKS}
    with pytest.raises(conformance.ConformanceError, match="expected NaN, never the command"):
        conformance.read_returns_finite_samples(conformance.Harness(
            make=lambda: _Careless(""), measures_current=False))


def test_a_careful_driver_passes_every_check() -> None:
    h = conformance.Harness(make=lambda: _Careless(""), period_s=0.05,
                            output_A=lambda d: d.current_A,  # type: ignore[attr-defined]
                            stop_output=_stop)
    assert conformance.run_all(h) == {c.__name__: None for c in conformance.CHECKS}
