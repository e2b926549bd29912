"""The visa driver's options through the strict schema, and the emulator's command line on
bad input (one message, no traceback)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import yaml

from vo2rig.cli.main import main
from vo2rig.config.rig import load_config
from vo2rig.config.schema import ConfigError
from vo2rig.instruments.config import MEASURES, MULTI_ELEMENT, SOURCES, VisaOptions
from vo2rig.instruments.dialects import DIALECTS
from vo2rig.instruments.driver import VisaDriver, plan_instruments

from _instruments_roles import emulator_roles, options

REPO = Path(__file__).resolve().parents[2]


def _roles(**changes: dict[str, Any]) -> dict[str, dict[str, Any]]:
    roles = emulator_roles(5025)
    for name, change in changes.items():
        roles[name] = {**roles[name], **change}
    return roles


def test_the_shipped_visa_config_loads() -> None:
    rig = load_config(REPO / "config" / "rig-visa.yaml").rig
    assert rig.driver.type == "visa" and isinstance(rig.driver.options, VisaOptions)
    assert [i.dialect.name for i in plan_instruments(rig.driver.options)] == [
        "keithley-2400", "keithley-dmm6500", "keysight-34465a", "keithley-2000"]
    assert VisaDriver.simulated is False and VisaDriver.Options is type(rig.driver.options)


@pytest.mark.parametrize(("changes", "message"), [
    ({"psd_voltmeter": {"dialect": "fluke-8846a"}}, "psd_voltmeter.dialect: expected one of"),
    ({"film_ohmmeter": {"wires": 3}}, "film_ohmmeter.wires: expected one of 2, 4"),
    ({"film_ohmmeter": {"range_ohm": 0}}, "film_ohmmeter.range_ohm: expected a number > 0"),
    ({"current_source": {"compliance_V": 500}}, "current_source.compliance_V"),
    ({"psd_voltmeter": {"nplc": 1000}}, "psd_voltmeter.nplc"),
    ({"psd_voltmeter": {"resource": " "}}, "psd_voltmeter.resource: must not be empty"),
    ({"rtd_ohmmeter": {"nplc_s": 1}}, "rtd_ohmmeter.nplc_s: unknown key"),
    ({"psd_voltmeter": {"resource": "TCPIP::127.0.0.1::5027::SOCKET"}},
     "psd_voltmeter.resource: TCPIP::127.0.0.1::5027::SOCKET is also the rtd_ohmmeter"),
    ({"psd_voltmeter": {"resource": "TCPIP::127.0.0.1::5025::SOCKET"}},
     "psd_voltmeter.dialect: TCPIP::127.0.0.1::5025::SOCKET is named with the dialects"),
])
def test_bad_options_name_the_key(changes: dict[str, dict[str, Any]], message: str) -> None:
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")):
        options(_roles(**changes))


def test_a_missing_role_is_named() -> None:
    roles = _roles()
    del roles["rtd_ohmmeter"]
    with pytest.raises(ConfigError, match="rtd_ohmmeter: missing required key"):
        options(roles)


def test_an_smu_may_also_measure_one_role_in_the_same_reply() -> None:
    opts = options(_roles(film_ohmmeter={"resource": "TCPIP::127.0.0.1::5025::SOCKET",
                                         "dialect": "keithley-2400"}))
    smu = plan_instruments(opts)[0]
    assert [n for n, _ in smu.roles] == ["current_source", "film_ohmmeter"]  # CURR, RES


def test_a_dmm_cannot_source_and_a_2400_cannot_read_temperature() -> None:
    with pytest.raises(ConfigError, match="current_source.dialect: keithley-2000 cannot "
                                          "source a current"):
        options(_roles(current_source={"dialect": "keithley-2000"}))
    with pytest.raises(ConfigError, match="rtd_ohmmeter.dialect: keithley-2400 cannot "
                                          "measure temp"):
        options(_roles(rtd_ohmmeter={"dialect": "keithley-2400", "measure": "temperature"}))
    with pytest.raises(ConfigError, match="psd_voltmeter.resource: .* a scpi-99 "
                                          "returns one reading per trigger"):
        options(_roles(current_source={"dialect": "scpi-99"},
                       psd_voltmeter={"resource": "TCPIP::127.0.0.1::5025::SOCKET",
                                      "dialect": "scpi-99"}))


def test_the_configs_capability_tables_agree_with_the_dialects() -> None:
    for name, dialect in DIALECTS.items():
        assert MEASURES[name] == set(dialect.functions), name
        assert (name in SOURCES) == dialect.can_source, name
        assert (name in MULTI_ELEMENT) == bool(dialect.elements), name


def test_the_safety_limit_may_not_exceed_the_source_range(tmp_path: Path) -> None:
    data = yaml.safe_load((REPO / "config" / "rig-visa.yaml").read_text())
    data["driver"]["options"]["current_source"]["range_A"] = 0.5
    path = tmp_path / "rig.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match="safety.current_limit_A: expected at most "
                                          "driver.options.current_source.range_A = 0.5"):
        load_config(path)


def test_the_emulator_refuses_a_config_without_visa_roles(capsys: pytest.CaptureFixture[str]
                                                          ) -> None:
    assert main(["instrument-emulator", "--config", str(REPO / "config" / "rig.yaml")]) == 2
    err = capsys.readouterr().err
    assert "driver.type: expected 'visa'" in err and "Traceback" not in err
    assert main(["instrument-emulator", "--config", "/nonexistent.yaml"]) == 2
    assert "no such file" in capsys.readouterr().err


def test_the_emulator_refuses_resources_that_are_not_local_sockets(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    data = yaml.safe_load((REPO / "config" / "rig-visa.yaml").read_text())
    data["driver"]["options"]["psd_voltmeter"]["resource"] = "GPIB0::24::INSTR"
    path = tmp_path / "rig.yaml"
    path.write_text(yaml.safe_dump(data))
    assert main(["instrument-emulator", "--config", str(path)]) == 2
    assert "'GPIB0::24::INSTR' is not a raw-socket resource" in capsys.readouterr().err
