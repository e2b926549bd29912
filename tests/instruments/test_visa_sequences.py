"""Sequences of start / stop / abort / reset / fault against the visa driver and the emulated
LAN instruments: the measured current (the source's read-back) is the command in force on
every tick, and zero by the next tick after an abort, a fault or a reset
(tests/_driver_sequences.py)."""

from __future__ import annotations

import pytest
from hypothesis import example, given, settings

from vo2rig.clock import WallClock
from vo2rig.instruments.driver import VisaDriver
from vo2rig.sensing.config import ChannelsConfig

from _driver_sequences import AGAIN, Plan, check, plans
from _hypothesis_budget import examples
from _instruments_emulator import lan_emulator

pytest.importorskip("pyvisa_py", reason="the visa extra (pip install 'vo2rig[visa]')")
pytestmark = [pytest.mark.wallclock]


def test_visa_against_the_emulated_instruments_keeps_the_current_in_force() -> None:
    with lan_emulator() as (_, opts):

        @settings(max_examples=examples(6), deadline=None)
        @given(plans(max_actions=6, max_ticks=4))
        @example(AGAIN)
        def prop(plan: Plan) -> None:
            check(lambda: VisaDriver(options=opts, channels=ChannelsConfig(),
                                     clock=WallClock()), plan, tol_A=1e-6)

        prop()
