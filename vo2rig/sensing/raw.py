"""The raw sample: one acquisition of the board's three channels, the measured Peltier
current and its status bits.

Below both the drivers, which fill it, and the simulated rig, which computes
what the board's ADCs would read into it; `vo2rig.sensing.channels` converts
its channels to engineering units. `vo2rig.drivers.base` re-exports it.
"""

from __future__ import annotations

from dataclasses import dataclass

# Status bits a board may set in `RawSample.flags`.
FLAG_WATCHDOG_TRIPPED = 1 << 0  # the board zeroed the current on a communication timeout
FLAG_ADC_OVERRANGE = 1 << 1  # one channel's ADC read at its rail
FLAG_CURRENT_LIMITED = 1 << 2  # the current source clamped the requested current
FLAG_STALE = 1 << 3  # set by the host driver: no fresh reply, this is the last good sample
# Set by a driver whose source reports its own state (the safety layer names the cause of an
# actuator mismatch with them; see vo2rig.loop.safety.ActuatorCheck):
FLAG_OUTPUT_OFF = 1 << 4  # the source's output is off: it drives no current
FLAG_COMPLIANCE = 1 << 5  # the source is at its compliance voltage: it drives less than asked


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
    # The Peltier current measured now: the source's read-back, the board's current monitor,
    # a DAQ input on a shunt. Not the command: the loop compares the two. NaN from a driver
    # that cannot measure it (`measures_current = False` on its class).
    current_meas_A: float = 0.0
    flags: int = 0  # FLAG_* bits

    @property
    def current_A(self) -> float:
        """The measured current under its name before the contract named it `current_meas_A`
        (drivers written against that contract keep working)."""
        return self.current_meas_A

    @current_A.setter
    def current_A(self, value: float) -> None:
        self.current_meas_A = value
