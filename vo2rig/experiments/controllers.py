"""Controllers by name, bound to a bench for one run.

- deflection: pid, hinf-paper, hinf, hinf-integral (`vo2rig.control.factory.make_law`,
  feedforward from the self-sensing calibration's branch-average curve when enabled);
- temperature: `temperature-pid`, a PID on the RTD temperature plus the inverse static
  Peltier map as feedforward (the paper's DAQ mode 1, used by the calibration sweep);
- current: `open-loop`, the program is the current (system identification).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from vo2rig.config.schema import num
from vo2rig.control.factory import make_law
from vo2rig.control.feedforward import PeltierMap
from vo2rig.control.laws import Limits, PidLaw

if TYPE_CHECKING:
    from vo2rig.experiments.session import Bench
    from vo2rig.loop.cycle import Law


class UnknownController(ValueError):
    pass


@dataclass(frozen=True)
class TemperatureControlConfig:
    """PID on the RTD temperature (A/C, A/(C s), A s/C); the plant sign is applied inside."""

    kp: float = num(0.1, ge=0)
    ki: float = num(0.004, ge=0)
    kd: float = num(0.0, ge=0)
    derivative_filter_s: float = num(1.0, gt=0)
    feedforward: bool = True  # add the inverse static Peltier map's current for the reference


@dataclass
class Binding:
    name: str
    law: Law | None
    describe: dict[str, Any]


class TemperatureLaw:
    """u = u_ff(T_ref) + PID(T_ref - T), bumpless from the current at start."""

    def __init__(self, cfg: TemperatureControlConfig, peltier: PeltierMap | None,
                 dt_s: float) -> None:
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


def bind_controller(name: str, bench: Bench, mode: str) -> Binding:
    rig = bench.rig
    dt = rig.loop.period_s
    if mode == "deflection":
        curve = bench.models.feedforward_arrays() if bench.models is not None else None
        law = make_law(name, rig.control, dt, branch_curve=curve,
                       controllers_dir=bench.loaded.resolve(rig.control.controllers_dir))
        return Binding(name, law, {"name": name, **law.describe()})
    if mode == "temperature":
        if name != "temperature-pid":
            raise UnknownController(f"temperature programs run with temperature-pid, not {name!r}")
        tc = rig.temperature_control
        peltier = PeltierMap(rig.control.feedforward.peltier) if tc.feedforward else None
        law = TemperatureLaw(tc, peltier, dt)
        return Binding(name, law, law.describe())
    if name != "open-loop":
        raise UnknownController(f"current programs run open-loop, not {name!r}")
    return Binding(name, None, {"name": "open-loop", "mode": "current"})
