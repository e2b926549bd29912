"""The simulated rig's per-step work done the plain way: the reference for its fast paths.

The rig feeds its film only where the temperature turns, the stage caches the static
temperature of the held current, and the Preisach output keeps the partial sum of its
memory's prefix (vo2rig/plant). These are the definitions those must equal, to the bit:
every internal step's temperature into the film, the static map every step, and the output
summed over the whole memory every time.
"""

from __future__ import annotations

import math

from vo2rig.plant.preisach import PreisachOperator
from vo2rig.plant.rig import SimRig
from vo2rig.plant.thermal import PeltierThermal


def output(op: PreisachOperator, shift: float = 0.0) -> float:
    """sum_k E(M_k, m_{k-1}) - E(M_k, m_k) over the whole memory, in order."""
    table = op.table
    st = op.stack
    prev_min = table.lo + shift
    total = 0.0
    for k in range(0, len(st), 2):
        peak = st[k] + shift
        total += table(peak, prev_min)
        if k + 1 < len(st):
            prev_min = st[k + 1] + shift
            total -= table(peak, prev_min)
    return total


def thermal_step(th: PeltierThermal) -> None:
    """One internal step with the static map evaluated afresh."""
    if th.delay_steps:
        delayed = th._delay[th._head]
        th._delay[th._head] = th.current_A
        th._head = (th._head + 1) % th.delay_steps
    else:
        delayed = th.current_A
    target = th.static_temperature(-delayed if th.cfg.reversed_wiring else delayed)
    t = th.temperature_C
    decay = th._decay_heating if target > t else th._decay_cooling
    th.temperature_C = target + (t - target) * decay


def advance_to(rig: SimRig, t_s: float) -> None:
    """SimRig.advance_to with every internal step's temperature into the film."""
    n = int(math.floor((t_s - rig.t_s) / rig.step_s + 1e-9))
    for _ in range(n):
        thermal_step(rig.thermal)
        rig.film.set_temperature(rig.thermal.temperature_C)
    if n > 0:
        rig.t_s += n * rig.step_s
