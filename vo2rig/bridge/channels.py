"""The board's channels: ADC ranges, code -> unit scaling and the current DAC.

Mirrors the board description and arithmetic in
`firmware_bridge/core/scaling.c` (the vo2rig Pico board: one ADS1220 for the
VO2 divider, one for the Pt100, an ADS1115 for the PSD and the current
monitor, an MCP4725 driving the bipolar Peltier current source). All
arithmetic is on integers so both implementations agree to the last digit; the
shared vectors check that.

Units on the wire: microvolts, micro-ohms, microamperes, microseconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final


@dataclass(frozen=True, slots=True)
class Channel:
    """One ADC channel: its resolution and the full scales the board can select."""

    name: str
    bits: int  # signed code range is [-2^(bits-1), 2^(bits-1) - 1]
    ranges: tuple[int, ...]  # selectable full scales in wire units, ascending

    @property
    def code_min(self) -> int:
        return -(1 << (self.bits - 1))

    @property
    def code_max(self) -> int:
        return (1 << (self.bits - 1)) - 1


FILM: Final = Channel("film", 24, (512_000, 1_024_000, 2_048_000, 2_500_000))  # uV
PSD: Final = Channel("psd", 16, (1_280_000, 2_560_000, 5_120_000, 10_240_000))  # uV
RTD: Final = Channel("rtd", 24, (202_500_000, 405_000_000, 810_000_000))  # uohm
CURRENT: Final = Channel("current", 16, (2_048_000,))  # uA, fixed range of the monitor
ADC_CHANNELS: Final = (FILM, PSD, RTD)

DAC_BITS: Final = 12
DAC_MID: Final = 1 << (DAC_BITS - 1)  # the code of zero current; the power-up code
DAC_MAX: Final = (1 << DAC_BITS) - 1
DAC_LSB_UA: Final = 500  # current per DAC code
ILIM_MAX_UA: Final = 1_000_000  # the current source's rating
WATCHDOG_MIN_MS: Final = 50
WATCHDOG_MAX_MS: Final = 10_000
WATCHDOG_DEFAULT_MS: Final = 500


def floor_div_pow2(num: int, shift: int) -> int:
    return num >> shift  # Python's >> floors, as the C helper does explicitly


def scale(code: int, bits: int, fs: int) -> int:
    """ADC code -> wire units, rounded half up: floor((code*fs + 2^(bits-2)) / 2^(bits-1))."""
    return floor_div_pow2(code * fs + (1 << (bits - 2)), bits - 1)


def at_rail(code: int, bits: int) -> bool:
    """True when the code sits at either end of the ADC range (overrange)."""
    return code >= (1 << (bits - 1)) - 1 or code <= -(1 << (bits - 1))


def select_range(channel: Channel, requested: int) -> int | None:
    """Index of the smallest full scale >= `requested`, or None if none covers it."""
    if requested <= 0:
        return None
    for i, fs in enumerate(channel.ranges):
        if fs >= requested:
            return i
    return None


def round_div(num: int, den: int) -> int:
    """num / den rounded half away from zero (den > 0)."""
    q, r = divmod(abs(num), den)
    if 2 * r >= den:
        q += 1
    return q if num >= 0 else -q


@dataclass(frozen=True, slots=True)
class CurrentCommand:
    dac_code: int
    i_set_uA: int  # the current the DAC code stands for
    limited: bool  # clamped by the configured limit or the DAC range


def command_current(i_uA: int, ilim_uA: int) -> CurrentCommand:
    """Requested current -> DAC code: clamp to +-ilim, quantise, clamp to the DAC range."""
    limited = False
    if i_uA > ilim_uA:
        i_uA, limited = ilim_uA, True
    elif i_uA < -ilim_uA:
        i_uA, limited = -ilim_uA, True
    code = DAC_MID + round_div(i_uA, DAC_LSB_UA)
    if code > DAC_MAX:
        code, limited = DAC_MAX, True
    elif code < 0:
        code, limited = 0, True
    return CurrentCommand(code, (code - DAC_MID) * DAC_LSB_UA, limited)


def dac_to_amps(code: int) -> float:
    return (code - DAC_MID) * DAC_LSB_UA / 1e6


def quantize(value: float, bits: int, fs: int, per_unit: float) -> int:
    """A physical value (volts, ohms, amperes) -> the ADC code an ideal converter returns.

    `per_unit` is the number of wire units per unit of the value (1e6 for uV/uohm/uA).
    Used by the emulator, which gets physics from an inner driver in SI units.
    """
    if not math.isfinite(value):
        return -(1 << (bits - 1)) if value < 0 else (1 << (bits - 1)) - 1
    code = math.floor(value * per_unit / fs * (1 << (bits - 1)) + 0.5)
    return max(-(1 << (bits - 1)), min((1 << (bits - 1)) - 1, code))
