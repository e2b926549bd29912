"""The Peltier stage: static current -> temperature map, first-order lag, dead time.

The model is Hammerstein: the delayed current passes the static map, whose
output the stage temperature follows with time constant tau. Integration is
exact for a current held over each internal step (zero-order hold), and the
transport delay is an exact shift by a whole number of internal steps (not a
Pade approximation).
"""

from __future__ import annotations

import math

from vo2rig.plant.config import ThermalConfig


class PeltierThermal:
    def __init__(self, cfg: ThermalConfig, step_s: float | None = None) -> None:
        self.cfg = cfg
        self.step_s = cfg.internal_step_s if step_s is None else step_s
        steps = cfg.dead_time_s / self.step_s
        self.delay_steps = int(round(steps))
        if abs(steps - self.delay_steps) > 1e-9:
            raise ValueError(
                f"dead_time_s {cfg.dead_time_s} is not a whole number of internal steps "
                f"of {self.step_s} s"
            )
        self.tau_heating_s = cfg.tau_s * (1.0 + cfg.tau_uncertainty * cfg.delta_heating)
        self.tau_cooling_s = cfg.tau_s * (1.0 + cfg.tau_uncertainty * cfg.delta_cooling)
        self._decay_heating = math.exp(-self.step_s / self.tau_heating_s)
        self._decay_cooling = math.exp(-self.step_s / self.tau_cooling_s)
        self.reset(cfg.ambient_C if cfg.initial_C is None else cfg.initial_C)

    def reset(self, temperature_C: float) -> None:
        self.temperature_C = temperature_C
        self.current_A = 0.0
        self._delay = [0.0] * self.delay_steps
        self._head = 0
        self._target_for = math.nan  # the delayed current whose static temperature is cached
        self._target = math.nan

    def static_temperature(self, current_A: float) -> float:
        """Steady-state temperature for a constant current (negative heats)."""
        cfg = self.cfg
        if current_A < 0.0:
            mag = -current_A
            rise = cfg.heating_gain_C_per_A * mag + cfg.heating_offset_C * math.tanh(
                mag / cfg.heating_knee_A
            )
            return cfg.ambient_C + rise
        return cfg.ambient_C - cfg.cooling_gain_C_per_A * current_A

    def set_current(self, current_A: float) -> float:
        """Command the source; returns the current it actually drives (compliance-limited)."""
        limit = self.cfg.current_limit_A
        self.current_A = max(-limit, min(limit, current_A))
        return self.current_A

    def step(self) -> None:
        """Advance one internal step with the current that left the source dead_time ago."""
        if self.delay_steps:
            delayed = self._delay[self._head]
            self._delay[self._head] = self.current_A
            self._head = (self._head + 1) % self.delay_steps
        else:
            delayed = self.current_A
        if delayed != self._target_for:  # the same current holds for several steps
            self._target_for = delayed
            self._target = self.static_temperature(
                -delayed if self.cfg.reversed_wiring else delayed)
        target = self._target
        t = self.temperature_C
        decay = self._decay_heating if target > t else self._decay_cooling
        self.temperature_C = target + (t - target) * decay
