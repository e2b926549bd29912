"""`vo2rig rig-check`: is a new rig wired as the config says? Read, then (optionally) pulse.

First every channel is read for a few seconds at zero current and each is judged on its own:
the film resistance within the divider's useful decades and neither open nor short, the PSD
within its span and not saturated, the RTD near room temperature, the source reporting zero
current, the noise of each channel, and no channel bit-identical throughout (disconnected).
Then, only when asked (`pulse=True`) and only if all of that passed, a small bounded heating
pulse (negative current heats; at most PULSE_MAX_A and the safety limit, for at most
PULSE_MAX_S, ramped at the safety slew limit) must make the RTD rise and the film resistance
fall: a swapped current sign, a dead source or a wrong channel each fail with their own
message. The pulse ends early on an over-temperature (safety.temperature_max_C or
MAX_RISE_C above the start) or a conclusive fall. Every path (done, failed check, Ctrl-C,
driver error, any exception) ends with `safe()` and `close()`: zero current.

The simulated rig runs on the virtual clock (a pulse takes milliseconds); hardware on the
wall clock.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from vo2rig.clock import Clock, VirtualClock, WallClock
from vo2rig.config.rig import LoadedConfig, RigConfig
from vo2rig.drivers.base import FLAG_ADC_OVERRANGE, FLAG_WATCHDOG_TRIPPED, Driver
from vo2rig.experiments.bench import make_driver
from vo2rig.experiments.pulse_limits import PULSE_MAX_A
from vo2rig.sensing.channels import divider_resistance, psd_deflection, rtd_temperature
from vo2rig.sensing.config import ChannelsConfig
from vo2rig.sensing.psd_calibration import calibrated_channels

MAX_RISE_C = 20.0  # the pulse stops once the RTD is this far above its start
ROOM_C = (15.0, 35.0)
MIN_RISE_C = 1.0  # the pulse must move the RTD at least this much
MIN_FALL = 0.02  # ... and the film resistance by at least this fraction
CONCLUSIVE_FALL_C = 2.0  # an RTD falling this far under a heating current ends the pulse
REST_CURRENT_A = 0.005
NOISE_LIMITS = {"film": 0.01, "psd": 1.0, "rtd": 0.1}  # relative R, um, C (one sd)


@dataclass(frozen=True)
class Check:
    name: str
    ok: bool
    value: str
    message: str = ""  # on failure: what is wrong and the likely cause

    def as_dict(self) -> dict[str, Any]:
        return {"name": self.name, "ok": self.ok, "value": self.value, "message": self.message}


@dataclass
class RigCheckReport:
    clock: str
    checks: list[Check] = field(default_factory=list)
    channels: dict[str, dict[str, float]] = field(default_factory=dict)
    pulse: dict[str, Any] | None = None

    @property
    def ok(self) -> bool:
        return all(c.ok for c in self.checks)

    def add(self, name: str, ok: bool, value: str, message: str = "") -> None:
        self.checks.append(Check(name, ok, value, "" if ok else message))

    def as_dict(self) -> dict[str, Any]:
        return {"ok": self.ok, "clock": self.clock, "checks": [c.as_dict() for c in self.checks],
                "channels": self.channels, "pulse": self.pulse}


@dataclass
class _Samples:
    film_V: list[float] = field(default_factory=list)
    psd_V: list[float] = field(default_factory=list)
    rtd_ohm: list[float] = field(default_factory=list)
    current_A: list[float] = field(default_factory=list)
    resistance_ohm: list[float] = field(default_factory=list)
    deflection_um: list[float] = field(default_factory=list)
    temperature_C: list[float] = field(default_factory=list)
    flags: int = 0


class _Reader:
    """One exchange per loop period on the clock: the current written (every period, as the
    loop does: it feeds a board's watchdog), then a sample read and converted."""

    def __init__(self, driver: Driver, clock: Clock, period_s: float,
                 channels: ChannelsConfig) -> None:
        self.driver, self.clock, self.period_s, self.ch = driver, clock, period_s, channels
        self._next = clock.now()

    def read(self, into: _Samples, current_A: float = 0.0) -> tuple[float, float]:
        """Write `current_A`, then one sample into `into`; returns (temperature_C, R_ohm)."""
        self._next += self.period_s
        self.clock.sleep_until(self._next)
        self.driver.write(current_A)
        s = self.driver.read()
        r = divider_resistance(self.ch.divider, s.film_V)
        t = rtd_temperature(self.ch.rtd, s.rtd_ohm)
        into.film_V.append(s.film_V)
        into.psd_V.append(s.psd_V)
        into.rtd_ohm.append(s.rtd_ohm)
        into.current_A.append(s.current_meas_A)
        into.resistance_ohm.append(r)
        into.deflection_um.append(psd_deflection(self.ch.psd, s.psd_V))
        into.temperature_C.append(t)
        into.flags |= s.flags
        return t, r


def _median(xs: list[float]) -> float:
    finite = [x for x in xs if math.isfinite(x)]
    return statistics.median(finite) if finite else math.nan


def _sd(xs: list[float]) -> float:
    finite = [x for x in xs if math.isfinite(x)]
    return statistics.pstdev(finite) if len(finite) > 1 else math.nan


def _ohm(r: float) -> str:
    if not math.isfinite(r):
        return str(r)
    for scale, unit in ((1e6, "Mohm"), (1e3, "kohm")):
        if abs(r) >= scale:
            return f"{r / scale:.4g} {unit}"
    return f"{r:.4g} ohm"


def _quiet_checks(rep: RigCheckReport, rig: RigConfig, q: _Samples,
                  ch: ChannelsConfig) -> None:
    safety = rig.safety
    r = _median(q.resistance_ohm)
    ref = ch.divider.reference_ohm
    lo, hi = max(ref / 100, safety.film_short_ohm), min(ref * 100, safety.film_open_ohm)
    if not math.isfinite(r) or r >= safety.film_open_ohm:
        rep.add("film resistance", False, _ohm(r), "the film reads open (at or above "
                f"safety.film_open_ohm = {_ohm(safety.film_open_ohm)}): the film is not "
                "connected (wire bond, connector), or the film channel is another input")
    elif r <= safety.film_short_ohm:
        rep.add("film resistance", False, _ohm(r), "the film reads short (at or below "
                f"safety.film_short_ohm = {_ohm(safety.film_short_ohm)}): the film channel is "
                "shorted or grounded, or the divider's excitation is missing")
    else:
        rep.add("film resistance", lo <= r <= hi, f"{_ohm(r)} (expected {_ohm(lo)} .. "
                f"{_ohm(hi)})", f"outside the divider's useful range, two decades either side "
                f"of channels.divider.reference_ohm = {_ohm(ref)}: check reference_ohm and "
                f"excitation_V against the board, or the film is not the one expected")
    noise = _sd(q.resistance_ohm) / r if r and math.isfinite(r) else math.nan
    rep.add("film noise", noise < NOISE_LIMITS["film"], f"{100 * noise:.3g} % of R (sd)",
            f"above {100 * NOISE_LIMITS['film']:g} %: an unshielded or loose film lead, or "
            f"mains pick-up; average more on the board")

    v = _median(q.psd_V)
    sat = min(safety.psd_saturation_V, ch.psd.saturation_V)
    d = psd_deflection(ch.psd, v)
    if not abs(v) < sat or q.flags & FLAG_ADC_OVERRANGE:
        rep.add("PSD", False, f"{v:.4g} V", f"saturated (|V| >= {sat:g} V or the ADC at its "
                "rail): the laser spot is off the detector, or the PSD's gain is too high")
    else:
        dlo, dhi = safety.deflection_min_um, safety.deflection_max_um
        rep.add("PSD", dlo <= d <= dhi, f"{v:.4g} V = {d:.3g} um (span {dlo:g} .. {dhi:g} um)",
                "outside the span at rest: re-align the spot, or calibrate the PSD "
                "(`vo2rig calibrate-psd`); check channels.psd.offset_V and sensitivity")
    sd = _sd(q.deflection_um)
    rep.add("PSD noise", sd < NOISE_LIMITS["psd"], f"{sd:.3g} um (sd)",
            f"above {NOISE_LIMITS['psd']:g} um: vibration, stray light or a noisy PSD amplifier")

    t = _median(q.temperature_C)
    rep.add("RTD", ROOM_C[0] <= t <= ROOM_C[1], f"{t:.3g} C (room: {ROOM_C[0]:g} .. "
            f"{ROOM_C[1]:g} C)", f"not room temperature at rest ({_ohm(_median(q.rtd_ohm))}): "
            f"an open or shorted RTD, the wrong channels.rtd.r0_ohm (Pt100 vs Pt1000), lead "
            f"resistance (2-wire), or the RTD on another channel")
    sd = _sd(q.temperature_C)
    rep.add("RTD noise", sd < NOISE_LIMITS["rtd"], f"{1000 * sd:.3g} mC (sd)",
            f"above {NOISE_LIMITS['rtd']:g} C: excitation current too low or a noisy lead")

    for name, xs in (("film_V", q.film_V), ("psd_V", q.psd_V), ("rtd_ohm", q.rtd_ohm)):
        if len(set(xs)) <= 1 and len(xs) > 2:
            rep.add(f"{name} alive", False, f"{xs[0]!r} x {len(xs)}", "the channel repeats the "
                    "same value bit for bit: disconnected input, a stuck ADC, or the driver "
                    "returning a cached sample")
    i = max(abs(x) for x in q.current_A)
    rep.add("current at rest", i < REST_CURRENT_A, f"{i * 1000:.3g} mA",
            "the source drives current with zero commanded: an offset at its modulation "
            "input, or the driver does not zero the output at open")
    if q.flags & FLAG_WATCHDOG_TRIPPED:
        rep.add("board watchdog", False, "tripped", "the board's watchdog zeroed the current: "
                "the link is too slow for its watchdog_s")
    rep.channels = {
        "resistance_ohm": {"median": r, "sd": _sd(q.resistance_ohm)},
        "deflection_um": {"median": _median(q.deflection_um), "sd": _sd(q.deflection_um)},
        "psd_V": {"median": v, "sd": _sd(q.psd_V)},
        "temperature_C": {"median": t, "sd": _sd(q.temperature_C)},
        "current_A": {"max_abs": i},
    }


def pulse_limit_A(rig: RigConfig) -> float:
    """The largest heating pulse this rig's limits allow rig-check (A, magnitude)."""
    return min(PULSE_MAX_A, rig.safety.current_limit_A, -rig.control.limits.min_A)


def _pulse(rep: RigCheckReport, rig: RigConfig, driver: Driver, reader: _Reader,
           base: _Samples, pulse_A: float, pulse_s: float) -> None:
    period = rig.loop.period_s
    target = -min(abs(pulse_A), pulse_limit_A(rig))  # negative current heats
    t_max = min(rig.safety.temperature_max_C, _median(base.temperature_C[-8:]) + MAX_RISE_C)
    t0 = _median(base.temperature_C[-8:])
    r0 = _median(base.resistance_ohm[-8:])
    step = rig.safety.slew_limit_A_per_s * period
    hold = _Samples()
    stopped = ""
    current = 0.0
    n = max(1, round(pulse_s / period))
    for _ in range(n + int(abs(target) / step) + 1):
        current = max(target, current - step)
        t, _r = reader.read(hold, current)
        if not math.isfinite(t) or t >= t_max:
            stopped = f"over-temperature ({t:.3g} C, limit {t_max:.3g} C)"
            break
        if t <= t0 - CONCLUSIVE_FALL_C:
            stopped = f"the RTD fell {t0 - t:.2g} C under a heating current"
            break
    if stopped:
        driver.safe()  # at once, as a safety trip does (the reads below write zero)
    else:
        while current < 0.0:  # down at the slew limit
            current = min(0.0, current + step)
            reader.read(_Samples(), current)
    after = _Samples()
    for _ in range(max(2, round(1.0 / period))):
        reader.read(after)
    k = max(2, min(len(hold.temperature_C), round(1.0 / period)))
    dt = _median(hold.temperature_C[-k:]) - t0
    dr = _median(hold.resistance_ohm[-k:]) / r0 - 1.0
    driven = _median(hold.current_A[len(hold.current_A) // 2:])
    rep.pulse = {"current_A": target, "duration_s": len(hold.temperature_C) * period,
                 "start_C": t0, "rise_C": dt, "resistance_change": dr,
                 "reported_current_A": driven, "stopped": stopped or None}
    if stopped.startswith("over"):
        rep.add("pulse", False, stopped, "the pulse was stopped, current zeroed: the stage "
                "heats faster than expected; lower --pulse-A or check the RTD's coupling")
    source_ok = abs(driven - target) <= 0.1 * abs(target) + REST_CURRENT_A
    if abs(driven) < REST_CURRENT_A:
        why = ("the source reports no current: a dead source, its output disabled (enable "
               "line), or the modulation input not wired")
    else:
        why = ("the reported current does not match the command: check the driver's "
               "volts-per-ampere scaling and offset")
    rep.add("pulse: source drives", source_ok, f"{driven:+.3g} A for {target:+.3g} A", why)
    if dt <= -MIN_RISE_C:
        why = (f"the RTD fell by {-dt:.2g} C under a heating current (negative current heats): "
               f"the current sign is inverted: the Peltier (or the source's output) is wired "
               f"backwards; swap the Peltier's leads, or invert the driver's current scaling")
    else:
        why = (f"the RTD moved only {dt:+.2g} C: no heat reaches the stage (dead source, open "
               f"Peltier), or the RTD is not on the heater or on another channel")
    rep.add("pulse: RTD rises", dt >= MIN_RISE_C, f"{dt:+.3g} C (expected >= +{MIN_RISE_C:g})",
            why)
    if dr >= MIN_FALL:
        why = (f"the film resistance rose {100 * dr:.2g} % (VO2's falls with temperature): the "
               f"stage cooled (inverted current sign) or the film input is another channel")
    else:
        why = (f"the film resistance changed only {100 * dr:+.2g} %: the film is not on the "
               f"heater, or the film input is another channel")
    rep.add("pulse: film resistance falls", dr <= -MIN_FALL,
            f"{100 * dr:+.3g} % (expected <= -{100 * MIN_FALL:g} %)", why)
    i = max(abs(x) for x in after.current_A)
    rep.add("pulse: back to zero current", i < REST_CURRENT_A, f"{1000 * i:.3g} mA",
            "the source still drives current after zero was commanded: check the driver's "
            "zero (offset) and the source's enable line")


def rig_check(loaded: LoadedConfig, *, pulse: bool = False, seconds: float = 3.0,
              pulse_A: float = 0.3, pulse_s: float = 20.0, driver: Driver | None = None,
              clock: Clock | None = None,
              on_phase: Callable[[str], None] | None = None) -> RigCheckReport:
    """Read every channel for `seconds`, judge them, then (with `pulse`) the heating pulse."""
    rig = loaded.rig
    if clock is None:
        clock = VirtualClock() if rig.driver.simulated else WallClock()
    rep = RigCheckReport("virtual" if isinstance(clock, VirtualClock) else "wall")
    say = on_phase or (lambda phase: None)
    channels = calibrated_channels(rig.channels, loaded.resolve)  # before the driver opens
    driver = driver or make_driver(rig, clock)
    try:
        driver.open()
        driver.write(0.0)
        reader = _Reader(driver, clock, rig.loop.period_s, channels)
        quiet = _Samples()
        say(f"reading every channel for {seconds:g} s at zero current")
        for _ in range(max(3, round(seconds / rig.loop.period_s))):
            reader.read(quiet)
        _quiet_checks(rep, rig, quiet, channels)
        if pulse and rep.ok:
            say(f"heating pulse: {-min(abs(pulse_A), pulse_limit_A(rig)):+.3g} A for "
                f"{pulse_s:g} s (Ctrl-C zeroes the current)")
            _pulse(rep, rig, driver, reader, quiet, pulse_A, pulse_s)
        elif pulse:
            rep.add("pulse", False, "not applied", "the channels failed above: fix them first")
    finally:
        driver.safe()
        driver.close()
    return rep
