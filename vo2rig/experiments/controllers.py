"""Controllers by name, bound to a bench for one run.

- deflection: pid, hinf-paper, hinf, hinf-integral (`vo2rig.control.factory.make_law`,
  feedforward from the self-sensing calibration's branch-average curve when enabled);
- temperature: `temperature-pid`, a PID on the RTD temperature plus the inverse static
  Peltier map as feedforward (the paper's DAQ mode 1, used by the calibration sweep);
- current: `open-loop`, the program is the current (system identification).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, cast

from vo2rig.control.factory import make_law
from vo2rig.control.feedforward import PeltierMap
from vo2rig.experiments.temperature import TemperatureLaw

if TYPE_CHECKING:
    from vo2rig.experiments.session import Bench
    from vo2rig.loop.cycle import Law


class UnknownController(ValueError):
    pass


@dataclass
class Binding:
    name: str
    law: Law | None
    describe: dict[str, Any]


def bind_controller(name: str, bench: Bench, mode: str) -> Binding:
    rig = bench.rig
    dt = rig.loop.period_s
    if mode == "deflection":
        arrays = bench.models.feedforward_arrays() if bench.models is not None else None
        # arrays serve as the (deflection, temperature) sequences the feedforward interpolates
        curve = cast(tuple[Sequence[float], Sequence[float]] | None, arrays)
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
