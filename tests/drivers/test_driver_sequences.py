"""Sequences of start / stop / abort / reset / fault against each driver's rig or fake: the
measured current is the command in force on every tick, and zero by the next tick after an
abort, a fault or a reset (tests/_driver_sequences.py). `visa` runs it in
tests/instruments/test_visa_sequences.py."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import pytest
from hypothesis import HealthCheck, example, given, settings

from vo2rig.bridge.config import SerialDriverConfig
from vo2rig.bridge.emulator import PtyEmulator
from vo2rig.bridge.serial_driver import SerialDriver
from vo2rig.clock import VirtualClock, WallClock
from vo2rig.config.rig import load_config
from vo2rig.drivers.daqmx import NidaqmxDriver
from vo2rig.drivers.sim import SimDriver

from _driver_sequences import AGAIN, Plan, check, plans
from _drivers_fake_nidaqmx import install
from _hypothesis_budget import examples

REPO = Path(__file__).resolve().parents[2]
RIG = load_config(REPO / "config" / "rig.yaml").rig
NIDAQMX = load_config(REPO / "config" / "rig-nidaqmx.yaml").rig
PLANS = settings(max_examples=examples(40), deadline=None,
                 suppress_health_check=[HealthCheck.function_scoped_fixture])


@PLANS
@given(plans())
@example(AGAIN)
def test_sim_keeps_the_current_in_force(plan: Plan) -> None:
    clock = VirtualClock()
    check(lambda: SimDriver(plant=RIG.plant, channels=RIG.channels, clock=clock), plan,
          tol_A=1e-12, channels=RIG.channels)


def test_nidaqmx_against_its_fake_keeps_the_current_in_force(
        monkeypatch: pytest.MonkeyPatch) -> None:
    install(monkeypatch)  # the fake nidaqmx module, its source modelled behind the AO
    opts = replace(NIDAQMX.driver.options, timing="software")

    @PLANS
    @given(plans())
    @example(AGAIN)
    def prop(plan: Plan) -> None:
        check(lambda: NidaqmxDriver(options=opts, channels=NIDAQMX.channels,
                                    clock=WallClock()), plan, tol_A=1e-12,
              channels=NIDAQMX.channels)

    prop()


@pytest.fixture
def board(tmp_path: Path) -> Iterator[PtyEmulator]:
    emu = PtyEmulator(SimDriver(plant=RIG.plant, channels=RIG.channels, clock=WallClock()),
                      tmp_path / "ttyVO2", seed=1, scan_reuse_s=0.0)
    emu.start_thread()
    try:
        yield emu
    finally:
        emu.close()


@pytest.mark.hil
def test_serial_against_the_emulated_board_keeps_the_current_in_force(
        board: PtyEmulator) -> None:
    # the loop's ticks follow one another as fast as the link answers (a virtual clock);
    # the board's DAC steps are 0.5 mA, its current monitor's 62.5 uA
    options = SerialDriverConfig(port=str(board.link), reply_timeout_s=0.04)

    @settings(max_examples=examples(8), deadline=None)
    @given(plans())
    @example(AGAIN)
    def prop(plan: Plan) -> None:
        check(lambda: SerialDriver(options=options, channels=RIG.channels, clock=WallClock()),
              plan, tol_A=1e-3, channels=RIG.channels)

    prop()


@pytest.mark.hil
@pytest.mark.parametrize(("command", "reason"), [
    ("output-off", "no current: "),  # the board cannot say why: its monitor reads 0
    ("peltier-open", "no current: "),
    ("compliance 0.1", "wrong range: measured -0.100 A for a command of -0.200 A"),
])
def test_the_emulated_boards_circuit_faults_trip_actuator_mismatch(
        board: PtyEmulator, command: str, reason: str) -> None:
    from vo2rig.loop import safety as sf
    from vo2rig.loop.cycle import FAULTED

    from _driver_sequences import run_plan

    driver = SerialDriver(options=SerialDriverConfig(port=str(board.link), reply_timeout_s=0.04),
                          channels=RIG.channels, clock=WallClock())
    driver.open()
    try:
        # drive -0.2 A, the fault (an emulator command) after tick 6, 0.5 s on: the trip
        ticks, _, _, cycle = run_plan(driver, [("start", 16, -0.2), ("stop", 1, 0.0)],
                                      RIG.channels, at_tick={6: lambda: board.command(command)})
    finally:
        driver.close()
        board.command("circuit-ok")
    fault = cycle.fault
    assert fault is not None and fault.code == sf.ACTUATOR_MISMATCH, (fault, ticks)
    assert fault.message.startswith(reason), fault.message
    assert cycle.state == FAULTED and ticks[-1][2] == 0.0
