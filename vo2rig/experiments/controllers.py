"""Controllers by name, bound to a bench for one run.

- deflection: pid, hinf-paper, hinf, hinf-integral (`vo2rig.control.factory.make_law`,
  feedforward from the self-sensing calibration's branch-average curve when enabled);
- temperature: `temperature-pid`, a PID on the RTD temperature plus the inverse static
  Peltier map as feedforward (the paper's DAQ mode 1, used by the calibration sweep);
- current: `open-loop`, the program is the current (system identification).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vo2rig.control.factory import make_law
from vo2rig.control.feedforward import PeltierMap
from vo2rig.control.temperature import TemperatureLaw

if TYPE_CHECKING:
    from vo2rig.config.rig import RigConfig
    from vo2rig.control.base import Law


class UnknownController(ValueError):
    """A controller the experiment does not run with; `kind` names the error for replies."""

    kind = "unknown_controller"


@dataclass
class Binding:
    name: str
    law: Law | None
    describe: dict[str, Any]


def bind_controller(name: str, mode: str, rig: RigConfig, controllers_dir: Path,
                    branch_curve: tuple[Any, Any] | None = None,
                    ) -> Binding:
    """The law for controller `name` on a program of `mode`.

    `controllers_dir` is resolved against the rig config's directory;
    `branch_curve` is the self-sensing calibration's (deflection_um,
    temperature_C) curve for the feedforward (two 1-D arrays), None without a model.
    """
    dt = rig.loop.period_s
    if mode == "deflection":
        law = make_law(name, rig.control, dt, branch_curve=branch_curve,
                       controllers_dir=controllers_dir)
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
