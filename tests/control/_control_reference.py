"""The hysteresis fit's Preisach features computed sample by sample: the reference.

`vo2rig.control.hysteresis._features` builds them per run of one memory prefix, as arrays;
this is the definition it must equal to the bit: per sample, the signed sum of the cell
overlaps of every (peak, valley) pair of the memory, in order.
"""

from __future__ import annotations

import math

import numpy as np

from vo2rig.control.hysteresis import HysteresisModel, HysteresisParams
from vo2rig.numeric import preisach_update


def features(temperature_C: np.ndarray, lo: float, h: float, n: int) -> np.ndarray:
    edges = lo + h * np.arange(n + 1)
    tri = np.tril_indices(n)
    diag = np.flatnonzero(tri[0] == tri[1])

    def overlap(a: float, b: float) -> np.ndarray:
        fa = np.clip((a - edges[:-1]) / h, 0.0, 1.0)
        fb = np.clip((edges[1:] - b) / h, 0.0, 1.0)
        v = np.outer(fa, fb)[tri]
        v[diag] = np.maximum(0.0, fa + fb - 1.0)
        return v

    out = np.zeros((len(temperature_C), len(tri[0])))
    stack: list[float] = []
    for k, t in enumerate(np.clip(temperature_C, lo, lo + n * h).tolist()):
        if not stack:
            stack.append(t)
        else:
            preisach_update(stack, t)
        acc = np.zeros(len(tri[0]))
        prev_min = lo
        for i in range(0, len(stack), 2):
            acc += overlap(stack[i], prev_min)
            if i + 1 < len(stack):
                prev_min = stack[i + 1]
                acc -= overlap(stack[i], prev_min)
        out[k] = acc
    return out


def run_model(params: HysteresisParams, temperature_C: np.ndarray) -> np.ndarray:
    """The model's output sample by sample: reset to the first, then `update` each."""
    model = HysteresisModel(params)
    t = np.asarray(temperature_C, float)
    if len(t) == 0:
        return np.zeros(0)
    model.reset(float(t[0]))
    return np.array([model.update(v) for v in t.tolist()])


class PlainModel:
    """The hysteresis model as first written: the memory a list moved by `preisach_update`,
    the Preisach sum term by term over the whole memory, the inverse's search as a plain
    loop. The kept running sums and the masked search must give its numbers exactly."""

    def __init__(self, params: HysteresisParams) -> None:
        self.m = HysteresisModel(params)
        self.reset(self.m.lo)

    def _clamp(self, u: float) -> float:
        m = self.m
        return m.t_min if u < m.t_min else (m.t_max if u > m.t_max else u)

    def reset(self, t: float) -> None:
        m = self.m
        t = m.t_min if not t > m.t_min else (m.t_max if t > m.t_max else t)
        self.stack = [m.clip_input(t)]
        self.input_C = t

    def output(self) -> float:
        return self.m.single_valued(self.input_C) + self.m._sum(self.stack)

    def trial(self, u: float) -> float:
        u = self._clamp(u)
        st = list(self.stack)
        preisach_update(st, self.m.clip_input(u))
        return self.m.single_valued(u) + self.m._sum(st)

    def update(self, t: float) -> float:
        if not math.isfinite(t):
            return self.output()
        t = self._clamp(t)
        self.input_C = t
        preisach_update(self.stack, self.m.clip_input(t))
        return self.output()

    def inverse(self, target_um: float, first_step_C: float = 0.05, max_step_C: float = 2.0,
                bisections: int = 14) -> float:
        t_min, t_max = self.m.t_min, self.m.t_max
        u0 = self.input_C
        y0 = self.trial(u0)
        if not math.isfinite(target_um) or target_um == y0:
            return u0
        direction = 1.0 if target_um > y0 else -1.0
        lo_u, lo_y = u0, y0
        step = first_step_C
        while True:
            u = lo_u + direction * step
            if direction > 0 and u >= t_max:
                u = t_max
            if direction < 0 and u <= t_min:
                u = t_min
            y = self.trial(u)
            if (y - target_um) * (lo_y - target_um) <= 0.0:
                break
            if u in (t_max, t_min):
                return u
            lo_u, lo_y = u, y
            step = min(2.0 * step, max_step_C)
        a, ya, b = lo_u, lo_y, u
        for _ in range(bisections):
            mid = 0.5 * (a + b)
            ym = self.trial(mid)
            if (ym - target_um) * (ya - target_um) <= 0.0:
                b = mid
            else:
                a, ya = mid, ym
        return 0.5 * (a + b)
