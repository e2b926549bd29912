"""Options of the visa driver for the instrument tests: roles on given resources."""

from __future__ import annotations

from typing import Any

from vo2rig.config.schema import build
from vo2rig.instruments.config import VisaOptions


def options(roles: dict[str, dict[str, Any]], **extra: Any) -> VisaOptions:
    """VisaOptions from plain role mappings, through the strict schema as a config is."""
    return build(VisaOptions, {**roles, **extra}, "test")


def emulator_roles(port: int) -> dict[str, dict[str, Any]]:
    """config/rig-visa.yaml's four instruments, on port .. port + 3."""
    res = "TCPIP::127.0.0.1::{}::SOCKET".format
    return {
        "current_source": {"resource": res(port), "dialect": "keithley-2400", "nplc": 0.5,
                           "compliance_V": 10.0, "range_A": 1.0},
        "film_ohmmeter": {"resource": res(port + 1), "dialect": "keithley-dmm6500",
                          "wires": 2, "range_ohm": 1e6},
        "rtd_ohmmeter": {"resource": res(port + 2), "dialect": "keysight-34465a",
                         "range_ohm": 1000.0},
        "psd_voltmeter": {"resource": res(port + 3), "dialect": "keithley-2000",
                          "range_V": 10.0},
    }
