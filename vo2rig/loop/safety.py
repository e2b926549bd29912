"""The safety layer: named limits on every sample, and the output limiter.

Each check is a small object with a name, a test and a message. `Safety.check`
runs them all on the converted sample and returns the first fault, which the
cycle turns into the safe state (zero current) in the same tick and latches
until an explicit reset. The output limiter clamps the current and its slew
rate; clamping is normal operation near the limits, so it is counted, not a
fault.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from vo2rig.loop.config import SafetyConfig

# Fault codes: stable strings for records, status and exit messages.
OVER_TEMPERATURE = "over_temperature"
UNDER_TEMPERATURE = "under_temperature"
DEFLECTION_RANGE = "deflection_out_of_range"
SENSOR_NAN = "sensor_nan"
FILM_OPEN = "film_open_circuit"
FILM_SHORT = "film_short_circuit"
PSD_SATURATED = "psd_saturated"
SENSOR_STUCK = "sensor_stuck"
DRIVER = "driver_error"
SENSING = "sensing_fault"
SCHEDULER = "scheduler_overrun"
BOARD_WATCHDOG = "board_watchdog"
EXCEPTION = "exception"
RECORD_IO = "record_io"  # the run record cannot be written (disk full, I/O error)


@dataclass(frozen=True)
class Fault:
    code: str
    message: str

    def as_dict(self) -> dict[str, str]:
        return {"code": self.code, "message": self.message}


class Check:
    """One named limit. `test` returns a message when the limit is violated, else None."""

    name = "check"

    def test(self, s: SampleView) -> str | None:  # pragma: no cover - interface
        raise NotImplementedError


class SampleView:
    """The converted sample the checks look at (filled in place each tick)."""

    __slots__ = ("t_s", "film_V", "psd_V", "rtd_ohm", "resistance_ohm", "temperature_C",
                 "deflection_actual_um", "deflection_self_um", "current_A")

    def __init__(self) -> None:
        self.t_s = 0.0
        self.film_V = self.psd_V = self.rtd_ohm = 0.0
        self.resistance_ohm = self.temperature_C = 0.0
        self.deflection_actual_um = self.deflection_self_um = 0.0
        self.current_A = 0.0  # the Peltier current applied while the sample was taken


class NotANumber(Check):
    name = SENSOR_NAN

    def test(self, s: SampleView) -> str | None:
        for label, value in (("film voltage", s.film_V), ("PSD voltage", s.psd_V),
                             ("RTD resistance", s.rtd_ohm), ("RTD temperature", s.temperature_C)):
            if math.isnan(value):
                return f"{label} is NaN"
        return None


class TemperatureLimits(Check):
    def __init__(self, cfg: SafetyConfig) -> None:
        self.lo, self.hi = cfg.temperature_min_C, cfg.temperature_max_C
        self.name = OVER_TEMPERATURE

    def test(self, s: SampleView) -> str | None:
        t = s.temperature_C
        if t > self.hi:
            self.name = OVER_TEMPERATURE
            return f"RTD temperature {t:.2f} C above the limit {self.hi:g} C"
        if t < self.lo:
            self.name = UNDER_TEMPERATURE
            return f"RTD temperature {t:.2f} C below the limit {self.lo:g} C"
        return None


class FilmCircuit(Check):
    def __init__(self, cfg: SafetyConfig) -> None:
        self.open_ohm, self.short_ohm = cfg.film_open_ohm, cfg.film_short_ohm
        self.name = FILM_OPEN

    def test(self, s: SampleView) -> str | None:
        r = s.resistance_ohm
        if r > self.open_ohm:
            self.name = FILM_OPEN
            return f"film resistance {r:.4g} ohm: open circuit (limit {self.open_ohm:g} ohm)"
        if r < self.short_ohm:
            self.name = FILM_SHORT
            return f"film resistance {r:.4g} ohm: short circuit (limit {self.short_ohm:g} ohm)"
        return None


class PsdSaturation(Check):
    name = PSD_SATURATED

    def __init__(self, cfg: SafetyConfig) -> None:
        self.limit = cfg.psd_saturation_V

    def test(self, s: SampleView) -> str | None:
        if abs(s.psd_V) >= self.limit:
            return f"PSD voltage {s.psd_V:.3f} V at saturation (limit +-{self.limit:g} V)"
        return None


class DeflectionRange(Check):
    name = DEFLECTION_RANGE

    def __init__(self, cfg: SafetyConfig, self_sensing: bool) -> None:
        self.lo, self.hi = cfg.deflection_min_um, cfg.deflection_max_um
        self.self_sensing = self_sensing  # without a model there is no self-sensed value

    def test(self, s: SampleView) -> str | None:
        if not self.lo <= s.deflection_actual_um <= self.hi:
            return (f"PSD deflection {s.deflection_actual_um:.2f} um outside "
                    f"[{self.lo:g}, {self.hi:g}] um")
        if self.self_sensing:
            y = s.deflection_self_um
            if not self.lo <= y <= self.hi:
                return (f"self-sensed deflection {y:.2f} um outside "
                        f"[{self.lo:g}, {self.hi:g}] um")
        return None


class Stuck(Check):
    """A frozen ADC or a dead link: raw channels that repeat bit for bit when they must not.

    A repeat alone is not evidence. A quantised channel legitimately repeats at a steady
    state: the simulated film ADC's noise (30-100 uV) is below its LSB (125 uV), so near a
    steady state its code can stay put for seconds (about 1 campaign point in 1000 repeated
    it for 5 s), and a real 16-bit ADC on a quiet divider does the same. A longer window
    only makes that rarer, and trips later on a real freeze. So a channel is stuck only
    with evidence that something froze it:

    - every raw channel bit-identical together for `stuck_s`: a dead link, a frozen
      acquisition or a driver returning its last sample (the fault injector's `stuck`).
      Three converters with noise of their own do not repeat together.
    - one channel bit-identical for `stuck_s` after the plant must have moved it: the
      Peltier current (the one applied while the sample was taken) left its value at the
      freeze by more than `stuck_current_A`, or (film and PSD) the RTD temperature left its
      value by more than `stuck_temperature_C`. 2 C moves the film by 5 LSB or more even on
      the metallic branch, where it is flattest (about 0.4 C per LSB); 0.1 A moves the stage
      by 2-6 C at steady state, 0.2-1.4 C within 5 s on lab-spread stages. A
      heater held at its current limit with a frozen film therefore trips on the
      temperature it makes.

    A single channel frozen while the current and the temperature stay put is not flagged:
    the plant is then at its operating point and the frozen value is the true one to within
    its noise; the moment either moves (a new reference, integral action on a frozen input,
    a drifting stage) the second rule runs.
    """

    name = SENSOR_STUCK
    LABELS = ("film voltage", "PSD voltage", "RTD resistance")

    def __init__(self, cfg: SafetyConfig) -> None:
        self.stuck_s = cfg.stuck_s
        self.current_A = cfg.stuck_current_A
        self.temperature_C = cfg.stuck_temperature_C
        self.reset()

    def reset(self) -> None:
        self._last = [math.nan, math.nan, math.nan]
        self._since = [0.0, 0.0, 0.0]  # when each channel took its current value
        self._i0 = [0.0, 0.0, 0.0]  # the current then
        self._t0 = [0.0, 0.0, 0.0]  # the RTD temperature then
        self._moved = [math.inf, math.inf, math.inf]  # when the plant must have moved it

    def test(self, s: SampleView) -> str | None:
        t, i, temp = s.t_s, s.current_A, s.temperature_C
        for c, v in enumerate((s.film_V, s.psd_V, s.rtd_ohm)):
            if v != self._last[c]:
                self._last[c], self._since[c], self._i0[c], self._t0[c] = v, t, i, temp
                self._moved[c] = math.inf
            elif self._moved[c] == math.inf and (
                    abs(i - self._i0[c]) > self.current_A
                    or (c != 2 and abs(temp - self._t0[c]) > self.temperature_C)):
                self._moved[c] = t
        frozen = min(t - since for since in self._since)
        if frozen >= self.stuck_s:
            return (f"every raw channel unchanged for {frozen:.1f} s (film {self._last[0]:.6g} V, "
                    f"PSD {self._last[1]:.6g} V, RTD {self._last[2]:.6g} ohm): "
                    "a dead link or a frozen acquisition")
        for c in range(3):
            if t - self._moved[c] >= self.stuck_s:
                return (f"{self.LABELS[c]} stuck at {self._last[c]:.6g} for "
                        f"{t - self._since[c]:.1f} s while the Peltier current "
                        f"({self._i0[c]:.3f} -> {i:.3f} A) or the RTD temperature "
                        f"({self._t0[c]:.2f} -> {temp:.2f} C) moved")
        return None


class Safety:
    def __init__(self, cfg: SafetyConfig, self_sensing: bool = True) -> None:
        self.cfg = cfg
        self.stuck = Stuck(cfg)
        # NaN first: every later check compares numbers
        self.checks: tuple[Check, ...] = (
            NotANumber(),
            TemperatureLimits(cfg),
            FilmCircuit(cfg),
            PsdSaturation(cfg),
            DeflectionRange(cfg, self_sensing),
            self.stuck,
        )

    def reset(self) -> None:
        self.stuck.reset()

    def check(self, s: SampleView) -> Fault | None:
        for c in self.checks:
            msg = c.test(s)
            if msg is not None:
                return Fault(c.name, msg)
        return None


class OutputLimiter:
    """Clamp the current to +-limit and its change to slew * dt per tick; count clamps."""

    def __init__(self, cfg: SafetyConfig, period_s: float) -> None:
        self.limit = cfg.current_limit_A
        self.max_step = cfg.slew_limit_A_per_s * period_s
        self.last = 0.0
        self.clamps = 0

    def reset(self, last_A: float = 0.0) -> None:
        self.last = last_A

    def apply(self, current_A: float) -> float:
        u = current_A
        lo, hi = self.last - self.max_step, self.last + self.max_step
        if u > hi:
            u = hi
        elif u < lo:
            u = lo
        if u > self.limit:
            u = self.limit
        elif u < -self.limit:
            u = -self.limit
        if u != current_A:
            self.clamps += 1
        self.last = u
        return u
