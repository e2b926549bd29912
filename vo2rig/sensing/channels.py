"""Raw channels <-> engineering units, shared by the simulated rig and real boards.

The board measures volts and ohms; the loop works in ohms of VO2 film, um of
deflection and degrees C. The forward functions (quantity -> raw) are what the
simulated rig's sensors compute; the inverse ones are what the loop applies to
every sample, whichever driver produced it.
"""

from __future__ import annotations

import math

from vo2rig.sensing.config import DividerConfig, PsdConfig, RtdConfig


def rtd_resistance(cfg: RtdConfig, temperature_C: float) -> float:
    """Callendar-Van Dusen: R(T) = R0 (1 + A T + B T^2 [+ C (T - 100) T^3 below 0 C])."""
    t = temperature_C
    poly = 1.0 + cfg.a * t + cfg.b * t * t
    if t < 0.0:
        poly += cfg.c * (t - 100.0) * t * t * t
    return cfg.r0_ohm * poly


def rtd_temperature(cfg: RtdConfig, resistance_ohm: float) -> float:
    """Inverse of `rtd_resistance`: closed form above 0 C, Newton steps below."""
    ratio = resistance_ohm / cfg.r0_ohm
    disc = cfg.a * cfg.a - 4.0 * cfg.b * (1.0 - ratio)
    if disc < 0.0:
        return math.nan
    t = (-cfg.a + math.sqrt(disc)) / (2.0 * cfg.b)
    if t >= 0.0:
        return t
    for _ in range(6):  # the C term is tiny: a few Newton steps converge to machine precision
        f = rtd_resistance(cfg, t) - resistance_ohm
        df = cfg.r0_ohm * (
            cfg.a + 2.0 * cfg.b * t + cfg.c * (4.0 * t * t * t - 300.0 * t * t)
        )
        t -= f / df
    return t


def divider_voltage(cfg: DividerConfig, film_ohm: float) -> float:
    return cfg.excitation_V * film_ohm / (film_ohm + cfg.reference_ohm)


def divider_resistance(cfg: DividerConfig, film_V: float) -> float:
    """Film resistance from the divider voltage; inf at (or past) the excitation (open film)."""
    gap = cfg.excitation_V - film_V
    if gap <= 0.0:
        return math.inf
    return cfg.reference_ohm * film_V / gap


def psd_voltage(cfg: PsdConfig, deflection_um: float) -> float:
    return cfg.offset_V + cfg.sensitivity_V_per_um * deflection_um


def psd_deflection(cfg: PsdConfig, psd_V: float) -> float:
    return (psd_V - cfg.offset_V) / cfg.sensitivity_V_per_um
