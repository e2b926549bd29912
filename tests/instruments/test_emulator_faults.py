"""The visa driver over pyvisa-py sockets to the emulated LAN instruments, and each of the
emulator's fault commands: ridden through, or a DriverError with the source output off
afterwards and a clean re-open."""

from __future__ import annotations

import dataclasses
import time

import pytest

from vo2rig.clock import WallClock
from vo2rig.drivers.base import FLAG_STALE, DriverError
from vo2rig.instruments.driver import VisaDriver
from vo2rig.instruments.transport import LanServer
from vo2rig.sensing.channels import divider_resistance
from vo2rig.sensing.config import ChannelsConfig

from _instruments_emulator import lan_emulator

pytest.importorskip("pyvisa_py", reason="the visa extra (pip install 'vo2rig[visa]')")
pytestmark = [pytest.mark.wallclock]

CH = ChannelsConfig()


def _source(emu: LanServer) -> object:
    return next(s.parser.device for s in emu.served if s.name == "current_source")


def _tick(drv: VisaDriver, current_A: float = -0.2) -> int:
    s = drv.read()
    drv.write(current_A)
    return s.flags


def test_reads_the_rig_through_four_instruments_within_a_tick() -> None:
    with lan_emulator() as (emu, opts):
        drv = VisaDriver(options=opts, channels=CH, clock=WallClock())
        drv.open()
        try:
            for _ in range(8):
                assert _tick(drv) == 0
                time.sleep(0.05)
            s = drv.read()
            # the rig at rest near 25 C: the film insulating, the RTD a Pt100 near 110 ohm
            assert 1e5 < divider_resistance(CH.divider, s.film_V) < 3e5
            assert 105 < s.rtd_ohm < 115
            assert s.current_A == pytest.approx(-0.2)
            assert _source(emu).output and _source(emu).level_A == pytest.approx(-0.2)
            counters = drv.health().counters
            # one query per instrument per tick (+ the open's), and the tick's I/O time
            assert counters["queries"] - counters["reads"] * 4 < 20
            assert 0 < counters["tick_io_us"] < 125_000
            assert emu.rig.reads <= counters["reads"] + 2  # one rig scan per tick
        finally:
            drv.close()
        assert not _source(emu).output and drv.health().detail == "closed"


def test_a_stall_shorter_than_the_timeout_is_ridden_through() -> None:
    with lan_emulator(timeout_s=0.1) as (emu, opts):
        drv = VisaDriver(options=opts, channels=CH, clock=WallClock())
        drv.open()
        try:
            _tick(drv)
            emu.command("stall 0.03 psd_voltmeter")
            assert _tick(drv) == 0
            assert drv.health().counters["timeouts"] == 0
        finally:
            drv.close()


def test_a_stall_past_the_timeout_is_ridden_through_and_its_late_reply_drained() -> None:
    with lan_emulator(timeout_s=0.05, max_missed_ticks=2) as (emu, opts):
        drv = VisaDriver(options=opts, channels=CH, clock=WallClock())
        drv.open()
        try:
            _tick(drv)
            emu.command("stall 0.08 psd_voltmeter")
            assert _tick(drv) & FLAG_STALE  # one timeout: the last values, flagged
            time.sleep(0.1)  # the late reply arrives meanwhile
            for _ in range(4):
                assert _tick(drv) == 0
                assert -4.5 < drv.read().psd_V < -3.0  # its own reply, not a stale one
            counters = drv.health().counters
            assert counters["timeouts"] == 1 and counters["bad_replies"] == 0
        finally:
            drv.close()


@pytest.mark.parametrize(("command", "message"), [
    ("stall 0.6 film_ohmmeter", "film_ohmmeter .*no reply to :FETC\\?;\\*ESR\\? within 100 ms"),
    ("error -222 rtd_ohmmeter", 'rtd_ohmmeter .*SCPI error while measuring: -222,"Data out '
                                'of range"'),
    ("reset current_source", "current_source .*the instrument was reset"),
    ("drop current_source", "current_source .*(no reply|Connection|Broken pipe|closed)"),
    ("drop psd_voltmeter", "psd_voltmeter .*(no reply|Connection|Broken pipe|closed)"),
])
def test_a_fault_is_a_driver_error_then_the_output_is_off_and_open_recovers(
        command: str, message: str) -> None:
    with lan_emulator() as (emu, opts):
        drv = VisaDriver(options=opts, channels=CH, clock=WallClock())
        drv.open()
        try:
            _tick(drv)
            assert _source(emu).output
            emu.command(command)
            with pytest.raises(DriverError, match=message):
                for _ in range(3):  # a dropped socket may take one write to notice
                    _tick(drv)
            drv.safe()  # what the loop's safety layer does on the DriverError
            deadline = time.monotonic() + 2.0
            while _source(emu).output and time.monotonic() < deadline:
                time.sleep(0.02)  # a stalled instrument answers once the stall ends
            assert not _source(emu).output and _source(emu).level_A == 0.0
            time.sleep(0.7 if command.startswith("stall") else 0.0)
            drv.open()  # the loop's fault reset: reconnect and configure anew
            assert _tick(drv) == 0 and _source(emu).output
        finally:
            drv.close()


def test_garbage_is_ridden_through_then_faults_when_it_persists() -> None:
    with lan_emulator(max_bad_replies=2) as (emu, opts):
        drv = VisaDriver(options=opts, channels=CH, clock=WallClock())
        drv.open()
        try:
            _tick(drv)
            emu.command("garbage 1 film_ohmmeter")
            assert _tick(drv) & FLAG_STALE
            assert _tick(drv) == 0  # the stream is in step again
            emu.command("garbage 3 psd_voltmeter")
            assert _tick(drv) & FLAG_STALE and _tick(drv) & FLAG_STALE
            with pytest.raises(DriverError, match="psd_voltmeter .*3 unreadable replies"):
                _tick(drv)
            drv.safe()
            assert not _source(emu).output
        finally:
            drv.close()


def test_an_unexpected_identity_and_a_missing_instrument_fail_open() -> None:
    with lan_emulator() as (emu, opts):
        wrong = dataclasses.replace(opts.psd_voltmeter, idn_contains="MODEL 2010")
        drv = VisaDriver(options=dataclasses.replace(opts, psd_voltmeter=wrong), channels=CH,
                         clock=WallClock())
        with pytest.raises(DriverError, match=r"\*IDN\? answered .*MODEL 2000"):
            drv.open()
        assert not _source(emu).output
        drv.close()
    # the emulator gone: nothing listens on the ports
    drv = VisaDriver(options=opts, channels=CH, clock=WallClock())
    with pytest.raises(DriverError, match="current_source .*Connection refused"):
        drv.open()
    drv.close()
