"""The driver conformance suite (vo2rig.drivers.conformance) against the visa driver and the
emulated LAN instruments, through pyvisa + pyvisa-py."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest

from vo2rig.clock import WallClock
from vo2rig.drivers import conformance
from vo2rig.drivers.base import Driver
from vo2rig.instruments.config import VisaOptions
from vo2rig.instruments.driver import VisaDriver
from vo2rig.instruments.transport import LanServer
from vo2rig.sensing.config import ChannelsConfig

from _instruments_emulator import lan_emulator

pytest.importorskip("pyvisa_py", reason="the visa extra (pip install 'vo2rig[visa]')")
pytestmark = [pytest.mark.wallclock]


@pytest.fixture
def bench() -> Iterator[tuple[LanServer, VisaOptions]]:
    with lan_emulator() as served:
        yield served


@pytest.mark.parametrize("check", conformance.CHECKS, ids=conformance.check_id)
def test_visa_against_the_emulated_instruments_conforms(
        check: Callable[[conformance.Harness], None],
        bench: tuple[LanServer, VisaOptions]) -> None:
    emu, opts = bench
    source: Any = next(s.parser.device for s in emu.served if s.name == "current_source")

    def stall(d: Driver) -> None:  # every instrument stops answering (a cut LAN cable)
        emu.command("stall 3600")

    check(conformance.Harness(
        make=lambda: VisaDriver(options=opts, channels=ChannelsConfig(), clock=WallClock()),
        wait=lambda s: time.sleep(0.01),
        output_A=lambda d: source.driven_A(),
        break_link=stall, ride_through_reads=opts.max_missed_ticks,
        # the source's output goes off at its front panel, behind the driver's back
        stop_output=lambda d: emu.command("output-off current_source")))
