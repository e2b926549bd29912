"""Fitting the hysteresis-aware model: a Preisach operator on x = log10 R.

Deflection against resistance is nearly single-valued; what remains is the
loop width g(x) = heating(x) - cooling(x), a few um at the onset of the
transition. The model is d = r(x) + sum_k w_k s_k(x history), see
`vo2rig.sensing.models.PreisachEvaluator`.

A major loop alone fixes only the marginals of a Preisach density, not how
thresholds pair up. The pairing chosen here is the level-set one: for every
level q of |g| (in steps of `quantum_um`), each interval of x where |g| > q
becomes one relay with that interval's ends as thresholds and weight
+/-quantum. The relays are nested, so a reversal inside the loop starts on a
curve that leaves the branch gradually, and a small reversal gives a small
loop; the major loop is reproduced exactly by construction.

The single-valued part r(x) is then fitted in the time domain: the relays are
run over the recording, and per x bin r is the midpoint of the lowest and
highest remaining deflection (robust quantiles, after a bin-mean baseline).
Where a branch is itself multi-valued in R (at the metallic end, where the
resistance turns back up with temperature while the deflection still grows),
no function of the resistance history can separate the samples; the
midpoint of their spread leaves half the spread as the worst error, the
least any single value can.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vo2rig.sensing.branches import bin_means, moving_average, resample_on_centres
from vo2rig.sensing.models import PreisachEvaluator


@dataclass(frozen=True)
class PreisachParams:
    grid_start: float
    grid_step: float
    table_um: np.ndarray
    relay_low: np.ndarray
    relay_high: np.ndarray
    relay_weight_um: np.ndarray

    def evaluator(self, deflection_range_um: tuple[float, float]) -> PreisachEvaluator:
        return PreisachEvaluator(
            self.grid_start, self.grid_step, self.table_um.tolist(), self.relay_low.tolist(),
            self.relay_high.tolist(), self.relay_weight_um.tolist(), deflection_range_um,
        )


def _crossing(x: np.ndarray, g: np.ndarray, i0: int, i1: int, q: float) -> float:
    """x where g crosses q between nodes i0 and i1 (linear)."""
    g0, g1 = g[i0], g[i1]
    if g1 == g0:
        return float(0.5 * (x[i0] + x[i1]))
    return float(x[i0] + (q - g0) / (g1 - g0) * (x[i1] - x[i0]))


def level_set_relays(
    x: np.ndarray, g: np.ndarray, quantum_um: float, min_width: float = 0.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Relays (low, high, weight) whose heating-minus-cooling contribution is g(x).

    Positive g (heating above cooling at equal R) gives relays of weight
    +quantum, negative g relays of weight -quantum. Intervals narrower than
    `min_width` are widened about their centre.
    """
    lows: list[float] = []
    highs: list[float] = []
    weights: list[float] = []
    last = len(x) - 1
    for sign in (1.0, -1.0):
        gs = np.maximum(sign * g, 0.0)
        top = float(gs.max()) if len(gs) else 0.0
        q = 0.5 * quantum_um
        while q < top:
            above = np.concatenate(([0], (gs > q).astype(np.int8), [0]))
            edges = np.diff(above)
            for s, e in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1,
                            strict=True):
                lo = _crossing(x, gs, int(s) - 1, int(s), q) if s > 0 else float(x[0])
                hi = _crossing(x, gs, int(e), int(e) + 1, q) if e < last else float(x[last])
                if hi - lo < min_width:
                    mid = 0.5 * (lo + hi)
                    lo, hi = mid - 0.5 * min_width, mid + 0.5 * min_width
                lows.append(lo)
                highs.append(hi)
                weights.append(sign * quantum_um)
            q += quantum_um
    return np.array(lows), np.array(highs), np.array(weights)


def run_relays(params: PreisachParams, x: np.ndarray) -> np.ndarray:
    """The relays' contribution along a sampled x history (the table is ignored)."""
    ev = params.evaluator((-np.inf, np.inf))
    out = np.empty(len(x))
    for i, xi in enumerate(x.tolist()):
        ev.update(xi)
        out[i] = ev.hysteretic_um
    return out


def fit_preisach(
    centres: np.ndarray,
    heating_um: np.ndarray,
    cooling_um: np.ndarray,
    x_t: np.ndarray,
    deflection_t: np.ndarray,
    *,
    smooth_samples: int = 9,
    quantum_um: float | None = None,
    min_width: float = 0.002,
    spread_quantile: float = 0.05,
) -> PreisachParams:
    """Fit relays to the branch difference and the table to the recording (see module doc).

    `centres`, `heating_um`, `cooling_um`: the binned branches on a uniform
    grid; `x_t`, `deflection_t`: the recording in time order (x = log10 R).
    """
    step = float(centres[1] - centres[0])
    g = moving_average(heating_um - cooling_um, 5)
    if quantum_um is None:
        quantum_um = max(0.01, float(np.max(np.abs(g))) / 64.0)
    low, high, weight = level_set_relays(centres, g, quantum_um, min_width)
    params = PreisachParams(float(centres[0]), step, np.zeros(len(centres)), low, high, weight)

    xs = moving_average(x_t, smooth_samples)
    ds = moving_average(deflection_t, smooth_samples)
    resid = ds - run_relays(params, xs)
    edges = np.concatenate(([centres[0] - step / 2], centres + step / 2))
    xc = np.clip(xs, edges[0], edges[-1])
    _, mx, (mr,) = bin_means(xc, [resid], edges)
    baseline = resample_on_centres(centres, mx, mr)
    # Midpoint of the spread about the baseline, per bin.
    dev = resid - np.interp(xc, centres, baseline)
    nb = len(centres)
    idx = np.clip(np.searchsorted(edges, xc, side="right") - 1, 0, nb - 1)
    order = np.argsort(idx, kind="stable")
    bounds = np.searchsorted(idx[order], np.arange(nb + 1))
    mid = np.full(nb, np.nan)
    for k in range(nb):
        sel = dev[order[bounds[k]:bounds[k + 1]]]
        if len(sel):
            lo, hi = np.quantile(sel, [spread_quantile, 1.0 - spread_quantile])
            mid[k] = 0.5 * (lo + hi)
    ok = np.isfinite(mid)
    mid = np.interp(centres, centres[ok], mid[ok]) if ok.any() else np.zeros(nb)
    table = baseline + mid
    return PreisachParams(float(centres[0]), step, table, low, high, weight)
