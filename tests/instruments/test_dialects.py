"""The dialect tables against pyvisa-sim instruments (instruments.yaml beside this file).

Each simulated instrument knows only its model's commands: a table sending one it lacks
fails at open with the instrument's command error. The readings and error bits come from
the YAML's replies, so the driver's parsing, unit mapping and error paths are tested
without a socket or a clock.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, get_args

import pytest

from vo2rig.clock import VirtualClock
from vo2rig.drivers.base import FLAG_CURRENT_LIMITED, FLAG_STALE, DriverError
from vo2rig.instruments.config import DialectName
from vo2rig.instruments.dialects import DIALECTS
from vo2rig.instruments.driver import VisaDriver
from vo2rig.sensing.channels import divider_resistance, rtd_resistance
from vo2rig.sensing.config import ChannelsConfig

from _instruments_roles import options

pyvisa = pytest.importorskip("pyvisa", reason="the visa extra (pip install 'vo2rig[visa]')")
pytest.importorskip("pyvisa_sim", reason="pyvisa-sim is in the test extra")

SIM = f"{Path(__file__).with_name('instruments.yaml')}@sim"
CH = ChannelsConfig()

ROLES: dict[str, dict[str, Any]] = {
    "current_source": {"resource": "TCPIP::10.0.0.1::5025::SOCKET", "dialect": "keithley-2400",
                       "nplc": 0.5, "compliance_V": 10.0, "range_A": 1.0},
    "film_ohmmeter": {"resource": "TCPIP::10.0.0.2::5025::SOCKET",
                      "dialect": "keithley-dmm6500", "range_ohm": 1e6},
    "rtd_ohmmeter": {"resource": "TCPIP::10.0.0.3::5025::SOCKET", "dialect": "keysight-34465a",
                     "measure": "temperature"},
    "psd_voltmeter": {"resource": "TCPIP::10.0.0.4::5025::SOCKET", "dialect": "keithley-2000",
                      "range_V": 10.0},
}


_RM: list[Any] = []


def _driver(roles: dict[str, dict[str, Any]] | None = None, **extra: Any) -> VisaDriver:
    if not _RM:  # one simulated bench for the module: parsing the YAML takes a while
        _RM.append(pyvisa.ResourceManager(SIM))
    rm = _RM[0]
    return VisaDriver(options=options(roles or ROLES, backend=SIM, **extra), channels=CH,
                      clock=VirtualClock(), resource_manager=rm)


def _with(role: str, **changes: Any) -> dict[str, dict[str, Any]]:
    return {**ROLES, role: {**ROLES[role], **changes}}


def test_the_config_names_exactly_the_dialect_tables() -> None:
    assert set(get_args(DialectName)) == set(DIALECTS)


def test_four_models_open_read_write_and_switch_the_output_off() -> None:
    drv = _driver()
    drv.open()
    try:
        s = drv.read()
        assert divider_resistance(CH.divider, s.film_V) == pytest.approx(2e4, rel=1e-9)
        assert s.rtd_ohm == pytest.approx(rtd_resistance(CH.rtd, 50.0))  # the 34465A's 50 C
        assert s.psd_V == pytest.approx(1.2345)
        assert s.current_A == 0.0 and s.flags == 0
        drv.write(-0.25)
        assert drv.read().current_A == pytest.approx(-0.25)  # the SMU reads back its level
        drv.write(-5.0)  # beyond the source's range: clamped and flagged
        s = drv.read()
        assert s.current_A == pytest.approx(-1.0) and s.flags & FLAG_CURRENT_LIMITED
        source = drv.instruments[0].session
        assert source.query(":OUTP?") == "ON"
        drv.safe()
        assert source.query(":OUTP?") == "OFF"
        assert source.query(":FETC?;:OUTP?;:SENS:VOLT:PROT:TRIP?;*ESR?") == "0.000000E+00;1;0;0"
        counters = drv.health().counters
        assert counters["reads"] == 3 and counters["tick_io_us"] > 0
    finally:
        drv.close()
    assert drv.health().detail == "closed"  # and the output was confirmed off
    drv.close()  # idempotent


def test_the_scpi99_dialect_drives_generic_instruments_unpipelined() -> None:
    usb = "USB0::0x1234::0x5678::SN{}::INSTR".format
    roles = {
        "current_source": {"resource": usb(1), "dialect": "scpi-99", "compliance_V": 5.0},
        "film_ohmmeter": {"resource": usb(2), "dialect": "scpi-99", "range_ohm": 1e6},
        "rtd_ohmmeter": {"resource": usb(3), "dialect": "scpi-99", "range_ohm": 1000.0},
        "psd_voltmeter": {"resource": usb(4), "dialect": "scpi-99", "range_V": 10.0},
    }
    drv = _driver(roles)
    drv.open()
    try:
        s = drv.read()
        assert s.rtd_ohm == pytest.approx(100.0) and s.psd_V == pytest.approx(100.0)
        assert divider_resistance(CH.divider, s.film_V) == pytest.approx(100.0)
    finally:
        drv.close()
    meters = _driver(roles, pipelined=False)
    meters.open()
    try:
        assert meters.read().psd_V == pytest.approx(100.0)  # one READ? each
    finally:
        meters.close()


def test_an_unexpected_identity_is_refused_at_open() -> None:
    drv = _driver(_with("psd_voltmeter", dialect="keysight-34465a"))
    with pytest.raises(DriverError, match=r"\*IDN\? answered .*MODEL 2000.* not the "
                                          r"configured keysight-34465a"):
        drv.open()
    assert drv.instruments[0].session is None  # every session closed again


def test_idn_contains_overrides_the_dialect_identity() -> None:
    drv = _driver(_with("psd_voltmeter", idn_contains="MODEL 2010"))
    with pytest.raises(DriverError, match="not the configured keithley-2000 \\(MODEL 2010\\)"):
        drv.open()


def test_a_command_the_model_lacks_fails_open_with_its_error_queue() -> None:
    # the DMM6500 commands on a Keithley 2000: its autozero command is not the 2000's
    drv = _driver(_with("psd_voltmeter", dialect="keithley-dmm6500",
                        idn_contains="MODEL 2000"))
    with pytest.raises(DriverError, match=r'SCPI error while configuring: -113,"Undefined '
                                          r'header"'):
        drv.open()


def test_a_compliance_that_does_not_read_back_fails_open() -> None:
    drv = _driver(_with("current_source", compliance_V=12.5))
    # the YAML's 2400 stores what it is sent; make it disagree by pre-setting another value
    original = drv._open_one

    def open_one(rm: Any, inst: Any) -> None:
        original(rm, inst)
        if inst.source is not None:
            inst.session.write(":SENS:VOLT:PROT 7")

    drv._open_one = open_one  # type: ignore[method-assign]
    with pytest.raises(DriverError, match="compliance voltage reads '7', configured 12.5 V"):
        drv.open()


@pytest.mark.parametrize(("resource", "message"), [
    ("TCPIP::10.0.0.5::5025::SOCKET", r'SCPI error while measuring: -222,"Data out of range"'),
    ("TCPIP::10.0.0.6::5025::SOCKET", r"the instrument was reset \(power-on bit"),
])
def test_an_error_bit_or_the_power_on_bit_in_a_reading_is_a_driver_error(
        resource: str, message: str) -> None:
    drv = _driver(_with("psd_voltmeter", resource=resource))
    drv.open()
    try:
        with pytest.raises(DriverError, match=message):
            drv.read()
        assert not drv.health().ok
    finally:
        drv.close()


def test_unreadable_replies_are_ridden_through_then_fault() -> None:
    drv = _driver(_with("psd_voltmeter", resource="TCPIP::10.0.0.7::5025::SOCKET"),
                  max_bad_replies=2)
    drv.open()
    try:
        for _ in range(2):
            assert drv.read().flags & FLAG_STALE
        with pytest.raises(DriverError, match="3 unreadable replies in a row"):
            drv.read()
        assert drv.health().counters["bad_replies"] == 3
    finally:
        drv.close()


@pytest.mark.filterwarnings("ignore:read string doesn.t end with termination")
def test_missing_resource_is_a_driver_error() -> None:
    drv = _driver(_with("psd_voltmeter", resource="TCPIP::10.9.9.9::5025::SOCKET"))
    # (pyvisa-sim opens any name and answers nothing; a LAN backend fails to connect)
    with pytest.raises(DriverError, match=r"^psd_voltmeter \(TCPIP::10.9.9.9::5025::SOCKET\)"):
        drv.open()


def test_an_open_film_reads_as_the_divider_at_its_excitation() -> None:
    drv = _driver()
    drv.open()
    try:
        inst = drv.instruments[1]
        assert inst.roles[0][0] == "film_ohmmeter"
        drv._take(inst, "+9.90000000E+37;0")
        drv._fill(drv._sample)
        assert math.isinf(divider_resistance(CH.divider, drv._sample.film_V))
    finally:
        drv.close()
