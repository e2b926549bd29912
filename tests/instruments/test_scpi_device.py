"""The emulated instruments without sockets: the SCPI interpreter in front of a device, on
a hand-turned clock, over a fake rig."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vo2rig.drivers.base import Health, RawSample
from vo2rig.instruments.device import ESR_CME, ESR_PON, InstrumentDevice, RigBackend
from vo2rig.instruments.dialects import DIALECTS
from vo2rig.instruments.driver import configure_commands, plan_instruments
from vo2rig.instruments.scpi import ScpiParser
from vo2rig.sensing.channels import divider_voltage
from vo2rig.sensing.config import ChannelsConfig

from _instruments_roles import emulator_roles, options

CH = ChannelsConfig()


class FakeRig:
    def __init__(self) -> None:
        self.current_A = 0.0
        self.reads = 0

    def open(self) -> None: ...
    def close(self) -> None: ...
    def safe(self) -> None:
        self.current_A = 0.0

    def health(self) -> Health:
        return Health(ok=True)

    def read(self) -> RawSample:
        self.reads += 1
        return RawSample(film_V=divider_voltage(CH.divider, 5e4), psd_V=1.5, rtd_ohm=110.0,
                         current_meas_A=self.current_A)

    def write(self, current_A: float) -> None:
        self.current_A = current_A


class Clock:
    t = 100.0

    def __call__(self) -> float:
        return self.t


def _parser(dialect: str, quantities: dict[str, str]) -> tuple[ScpiParser, FakeRig, Clock]:
    rig, clock = FakeRig(), Clock()
    device = InstrumentDevice("x", DIALECTS[dialect], RigBackend(rig, CH), quantities,
                              clock=clock)
    return ScpiParser(device), rig, clock


def test_the_driver_configuration_is_accepted_by_each_emulated_model() -> None:
    for inst in plan_instruments(options(emulator_roles(5025))):
        from vo2rig.instruments.driver import role_function
        from vo2rig.instruments.emulator import _QUANTITY

        quantities = {role_function(n, r): _QUANTITY[(n, role_function(n, r))]
                      for n, r in inst.roles}
        parser, _, _ = _parser(inst.dialect.name, quantities)
        for command in ["*RST", "*CLS", *configure_commands(inst)]:
            parser.handle(command)
        assert parser.undefined == 0 and parser.handle("*ESR?").text == "0", inst.label


def test_a_pipelined_reading_is_ready_after_its_integration_and_joins_the_esr() -> None:
    parser, rig, clock = _parser("keysight-34465a", {"fres": "rtd_ohm"})
    for c in (':SENS:FUNC "FRES"', ":SENS:FRES:NPLC 10", ":SENS:FRES:RANG 1000",
              ":SENS:FRES:ZERO:AUTO OFF", "*ESR?"):
        parser.handle(c)
    assert parser.handle(":INIT").text is None
    reply = parser.handle(":FETC?;*ESR?")
    assert reply.text == "+1.10000000E+02;0"
    assert reply.ready_at == pytest.approx(100.0 + 10 / 50 + 0.001)
    parser.handle(":SENS:FRES:ZERO:AUTO ON")
    parser.handle(":INIT")
    assert parser.handle(":FETC?").ready_at == pytest.approx(100.0 + 2 * 10 / 50 + 0.001)
    assert rig.reads == 1  # one scan serves both readings (within the scan period)


def test_an_unknown_command_is_error_113_in_the_queue_and_the_esr() -> None:
    parser, _, _ = _parser("keithley-2000", {"volt": "psd_V"})
    assert parser.handle(":SENS:VOLT:DC:ZERO:AUTO OFF").text is None  # the 34465A's form
    assert int(parser.handle("*ESR?").text or "0") & ESR_CME
    assert parser.handle(":SYST:ERR?").text == '-113,"Undefined header"'
    assert parser.handle(":SYST:ERR?").text == '+0,"No error"'


def test_fetch_without_a_trigger_reports_error_230_and_reset_sets_power_on() -> None:
    parser, _, _ = _parser("keithley-2000", {"volt": "psd_V"})
    parser.handle("*CLS")
    assert parser.handle(":FETC?;*ESR?").text == "+9.91000000E+37;16"
    parser.device.reset(power_on=True)
    assert int(parser.handle("*ESR?").text or "0") & ESR_PON


def test_the_source_drives_the_rig_only_with_its_output_on() -> None:
    parser, rig, _ = _parser("keithley-2400", {"curr": "current_A"})
    parser.handle(":SOUR:CURR:RANG 1")
    parser.handle(":SOUR:CURR:LEV -5.000000E-01")
    assert rig.current_A == 0.0
    parser.handle(":OUTP ON")
    assert rig.current_A == -0.5 and parser.handle(":OUTP?").text == "1"
    parser.handle(":SOUR:CURR:LEV -2.0")  # beyond the range: refused, level kept
    assert rig.current_A == -0.5 and parser.handle(":SYST:ERR?").text.startswith("-222")
    parser.handle(':SENS:FUNC "CURR";:FORM:ELEM CURR;:INIT')
    assert parser.handle(":FETC?").text == "-5.00000000E-01"
    parser.handle(":OUTP OFF")
    assert rig.current_A == 0.0 and parser.handle(":OUTP?").text == "0"


def test_a_reading_past_its_fixed_range_is_the_overload_value() -> None:
    parser, _, _ = _parser("keithley-dmm6500", {"res": "film_ohm"})
    for c in (':SENS:FUNC "RES"', ":SENS:RES:RANG:AUTO OFF", ":SENS:RES:RANG 1E+04",
              ":INIT"):
        parser.handle(c)
    assert parser.handle(":FETC?").text == "+9.90000000E+37"  # 50 kohm on the 10 kohm range


FUZZED, _, _ = _parser("keithley-2400", {"curr": "current_A"})


@settings(max_examples=15)
@given(st.text(max_size=80))
def test_any_line_gets_an_answer_or_an_error_never_an_exception(line: str) -> None:
    parser = FUZZED
    parser.handle(line)
    parser.handle(line + ";*ESR?")
