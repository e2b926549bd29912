"""Numeric helpers shared by sibling packages that may not import each other (numpy only).

`control` (cascade's deflection-temperature hysteresis fit) and `sensing` (the self-sensing
Preisach fit) both regress on a piecewise-linear table; the layers keep them apart, so the
table's basis lives here, below both.
"""

from __future__ import annotations

import numpy as np


def hat_weights(x: np.ndarray, start: float, step: float, nodes: int) -> np.ndarray:
    """Piecewise-linear interpolation weights of x on a uniform node grid (clamped).

    Row k holds the weights of x[k] on the `nodes` nodes start, start + step, ...: two
    neighbouring entries summing to one, so a table's values v give the interpolant as
    `hat_weights(x, ...) @ v`.
    """
    f = np.clip((x - start) / step, 0.0, nodes - 1 - 1e-12)
    i = f.astype(int)
    w = f - i
    out = np.zeros((len(x), nodes))
    rows = np.arange(len(x))
    out[rows, i] += 1.0 - w
    out[rows, i + 1] += w
    return out
