"""Relay states computed relay by relay: the reference for `relay_states`.

`vo2rig.sensing.hysteresis.relay_states` scans per distinct threshold; this is the
definition it must equal: per relay, the state at its last sample at or beyond one of its
thresholds, the fresh-start rule at the first sample.
"""

from __future__ import annotations

import numpy as np


def relay_states(x: np.ndarray, low: np.ndarray, high: np.ndarray, x_lo: float,
                 x_hi: float, rows: np.ndarray | None = None) -> np.ndarray:
    xc = np.clip(np.asarray(x, dtype=float), x_lo, x_hi)
    n, m = len(xc), len(low)
    sel = np.arange(n) if rows is None else np.asarray(rows)
    out = np.zeros((len(sel), m))
    if n == 0:
        return out
    for r in range(m):
        lo, hi = float(low[r]), float(high[r])
        x0 = float(xc[0])
        state = x0 >= hi or (x0 > lo and hi - x0 < x0 - lo)
        states = [state]
        for v in xc[1:].tolist():
            if v >= hi:
                state = True
            elif v <= lo:
                state = False
            states.append(state)
        out[:, r] = np.array(states, dtype=float)[sel]
    return out
