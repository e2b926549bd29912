"""System identification from open-loop current steps (Table I): gain, time constant, dead time.

Each step from rest is fitted with Smith's two-point method on the recorded RTD
temperature: with T28 and T63 the times at which the response reaches
1 - e^(-1/3) (28.3 %) and 1 - e^(-1) (63.2 %) of its final change,
tau = 1.5 (T63 - T28) and the dead time is T63 - tau; exact for a
first-order-plus-dead-time response. The steady state is the mean over the
last `tail_s` of the hold.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class StepFit:
    current_A: float
    start_C: float
    steady_C: float
    gain_C_per_A: float
    tau_s: float
    dead_time_s: float

    def as_dict(self) -> dict[str, float]:
        return {k: round(float(getattr(self, k)), 4) for k in self.__dataclass_fields__}


def crossing(x: np.ndarray, y: np.ndarray, level: float) -> float:
    """First x where y crosses `level` (in the direction y moves), linearly interpolated."""
    above = (y >= level) if y[-1] > y[0] else (y <= level)
    i = int(np.argmax(above))
    if i == 0:
        return float(x[0])
    x0, x1, y0, y1 = x[i - 1], x[i], y[i - 1], y[i]
    return float(x0 + (level - y0) * (x1 - x0) / (y1 - y0))


def fit_step(t_s: np.ndarray, temperature_C: np.ndarray, current_A: float,
             tail_s: float = 20.0) -> StepFit:
    """Fit one step; t_s starts at the step (t = 0 is when the current changed)."""
    start = float(temperature_C[0])
    steady = float(np.mean(temperature_C[t_s >= t_s[-1] - tail_s]))
    rise = steady - start
    t28 = crossing(t_s, temperature_C, start + (1.0 - math.exp(-1.0 / 3.0)) * rise)
    t63 = crossing(t_s, temperature_C, start + (1.0 - math.exp(-1.0)) * rise)
    tau = 1.5 * (t63 - t28)
    return StepFit(current_A, start, steady, rise / current_A if current_A else np.nan, tau,
                   t63 - tau)


def fit_steps(t_s: np.ndarray, current_A: np.ndarray, temperature_C: np.ndarray,
              tail_s: float = 20.0) -> list[StepFit]:
    """Find each step from 0 A in an open-loop recording and fit it."""
    fits = []
    nonzero = np.abs(current_A) > 1e-9
    edges = np.flatnonzero(np.diff(nonzero.astype(int)))
    starts = [i + 1 for i in edges if nonzero[i + 1]]
    for i0 in starts:
        stop = i0 + int(np.argmax(~nonzero[i0:])) if not nonzero[i0:].all() else len(nonzero)
        seg = slice(i0, stop)
        t = t_s[seg] - t_s[i0]
        if len(t) < 10:
            continue
        fits.append(fit_step(t, temperature_C[seg], float(current_A[i0]), tail_s))
    return fits
