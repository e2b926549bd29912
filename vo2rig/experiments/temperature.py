"""Temperature control on the RTD (the paper's DAQ mode 1): config and law."""

from __future__ import annotations

from typing import Any

from vo2rig.control.config import TemperatureControlConfig


class TemperatureLaw:
    """u = u_ff(T_ref) + PID(T_ref - T), bumpless from the current at start."""

    def __init__(self, cfg: TemperatureControlConfig, peltier: Any, dt_s: float) -> None:
        from vo2rig.control.laws import Limits, PidLaw  # the run-time law, not the config

        self.name = "temperature-pid"
        self.cfg = cfg
        self.peltier = peltier
        self.pid = PidLaw(self.name, cfg.kp, cfg.ki, cfg.kd, dt_s,
                          derivative_filter_s=cfg.derivative_filter_s,
                          derivative_on_measurement=True, limits=Limits())
        self._u0: float | None = 0.0
        self._ff = 0.0

    def reset(self, u0_A: float = 0.0) -> None:
        self._u0 = u0_A

    def step(self, error: float, measurement: float) -> float:
        ref = error + measurement
        self._ff = float(self.peltier.current(ref)) if self.peltier is not None else 0.0
        if self._u0 is not None:
            self.pid.reset(self._u0 - self._ff)
            self._u0 = None
        return self._ff + self.pid.step(error, measurement)

    def applied(self, current_A: float) -> None:
        self.pid.applied(current_A - self._ff)

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "mode": "temperature", "kp": self.cfg.kp,
                "ki": self.cfg.ki, "kd": self.cfg.kd,
                "derivative_filter_s": self.cfg.derivative_filter_s,
                "feedforward": "inverse static Peltier map" if self.peltier else None,
                "pid": self.pid.describe()}
