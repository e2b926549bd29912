"""The LAN-instrument emulator assembled: the instruments a `visa` driver config names.

Each distinct resource of the config's roles becomes one emulated instrument
of the roles' dialect (`device`), behind its SCPI interpreter (`scpi`), on
the TCP port of its resource (`transport`), all measuring one simulated rig.
"""

from __future__ import annotations

import dataclasses
import re
from typing import Any, TextIO

from vo2rig.drivers.base import Driver
from vo2rig.instruments.config import VisaOptions
from vo2rig.instruments.device import InstrumentDevice, RigBackend
from vo2rig.instruments.dialects import DIALECTS
from vo2rig.instruments.driver import role_function
from vo2rig.instruments.scpi import ScpiParser
from vo2rig.instruments.transport import LanServer
from vo2rig.sensing.config import ChannelsConfig

_SOCKET = re.compile(r"TCPIP\d*::([^:]+)::(\d+)::SOCKET", re.IGNORECASE)
_QUANTITY = {("current_source", "curr"): "current_A", ("film_ohmmeter", "res"): "film_ohm",
             ("film_ohmmeter", "fres"): "film_ohm", ("rtd_ohmmeter", "fres"): "rtd_ohm",
             ("rtd_ohmmeter", "temp"): "rtd_C", ("psd_voltmeter", "volt"): "psd_V"}


def socket_port(resource: str) -> int:
    """The port of a `TCPIP::host::port::SOCKET` resource; ValueError for any other."""
    m = _SOCKET.fullmatch(resource.strip())
    if m is None:
        raise ValueError(f"{resource!r} is not a raw-socket resource "
                         "(TCPIP::127.0.0.1::PORT::SOCKET): the emulator serves only those")
    return int(m.group(2))


def shifted(options: VisaOptions, port_shift: int) -> VisaOptions:
    """`options` with each raw-socket resource's port moved by `port_shift` (the driver's
    side of `--port`)."""
    def move(role: Any) -> Any:
        port = socket_port(role.resource)
        return dataclasses.replace(role, resource=_SOCKET.sub(
            lambda m: f"TCPIP::{m.group(1)}::{port + port_shift}::SOCKET", role.resource))

    return dataclasses.replace(
        options, current_source=move(options.current_source),
        film_ohmmeter=move(options.film_ohmmeter), rtd_ohmmeter=move(options.rtd_ohmmeter),
        psd_voltmeter=move(options.psd_voltmeter))


def build_emulator(options: VisaOptions, channels: ChannelsConfig, inner: Driver, *,
                   port_shift: int = 0, status_interval_s: float = 1.0,
                   status_out: TextIO | None = None, seed: int | None = None) -> LanServer:
    """The instruments of `options` on their ports (+ `port_shift`), measuring `inner`."""
    rig = RigBackend(inner, channels)
    groups: dict[str, list[str]] = {}
    for name, role in options.roles().items():
        groups.setdefault(role.resource, []).append(name)
    served = []
    roles = options.roles()
    for resource, names in groups.items():
        port = socket_port(resource) + port_shift
        dialect = DIALECTS[roles[names[0]].dialect]
        quantities = {}
        for n in names:
            key = role_function(n, roles[n])
            quantities[key] = _QUANTITY[(n, key)]
        device = InstrumentDevice("+".join(names), dialect, rig, quantities)
        served.append(("+".join(names), port, ScpiParser(device)))
    return LanServer(served, rig, status_interval_s=status_interval_s, status_out=status_out,
                     seed=seed)
