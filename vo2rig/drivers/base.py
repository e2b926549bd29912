"""The driver interface: what the control loop needs from a DAQ board.

A driver is a small lifecycle object (open -> read/write ... -> safe -> close)
that speaks raw channels only: volts and ohms as the board measures them.
Converting those to resistance, deflection and temperature is done by
`vo2rig.sensing.channels`, so the same conversion serves the simulated rig and
the real board.

Sign convention of the actuator: the current is the Peltier current in
amperes as the current source drives it; negative current heats.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

# Status bits a board may set in `RawSample.flags`.
FLAG_WATCHDOG_TRIPPED = 1 << 0  # the board zeroed the current on a communication timeout
FLAG_ADC_OVERRANGE = 1 << 1  # one channel's ADC read at its rail
FLAG_CURRENT_LIMITED = 1 << 2  # the current source clamped the requested current
FLAG_STALE = 1 << 3  # set by the host driver: no fresh reply, this is the last good sample


class DriverError(RuntimeError):
    """The driver could not read or write: lost link, timeout, bad reply."""


@dataclass(slots=True)
class RawSample:
    """One acquisition of the three channels.

    Drivers reuse one instance and overwrite it on every `read`, so the tick
    path allocates nothing; copy the fields if you need to keep them.
    """

    t_s: float = 0.0  # the board's (or simulation's) timestamp of the acquisition
    film_V: float = 0.0  # voltage across the VO2 film, low side of the divider
    psd_V: float = 0.0  # position-sensitive detector output
    rtd_ohm: float = 0.0  # platinum RTD resistance at the heater
    current_A: float = 0.0  # current the source is driving now, as the board reports it
    flags: int = 0  # FLAG_* bits


@dataclass(frozen=True, slots=True)
class Health:
    ok: bool
    detail: str = ""
    counters: dict[str, int] = field(default_factory=dict)


@runtime_checkable
class Driver(Protocol):
    """What every DAQ driver provides. All methods are called from the loop thread."""

    def open(self) -> None:
        """Connect and configure; on return the current is zero."""

    def read(self) -> RawSample:
        """Acquire one sample (raises DriverError). The object is reused."""

    def write(self, current_A: float) -> None:
        """Command the Peltier current (raises DriverError)."""

    def safe(self) -> None:
        """Command zero current. Best effort: never raises."""

    def close(self) -> None:
        """Leave the hardware with zero current and release it. Idempotent."""

    def health(self) -> Health:
        """Link state and counters (frames, errors, reconnects)."""
