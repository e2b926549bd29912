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

# The sample type and its status bits live below the drivers (the simulated rig fills one too).
from vo2rig.sensing.raw import (
    FLAG_ADC_OVERRANGE,
    FLAG_CURRENT_LIMITED,
    FLAG_STALE,
    FLAG_WATCHDOG_TRIPPED,
    RawSample,
)

__all__ = ["FLAG_ADC_OVERRANGE", "FLAG_CURRENT_LIMITED", "FLAG_STALE", "FLAG_WATCHDOG_TRIPPED",
           "Driver", "DriverError", "Health", "RawSample"]


class DriverError(RuntimeError):
    """The driver could not read or write: lost link, timeout, bad reply."""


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
