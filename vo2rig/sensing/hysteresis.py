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

import math
from dataclasses import dataclass

import numpy as np

from vo2rig.numeric import hat_weights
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


# -- identified weights: a discretised Preisach plane fitted on major loop + FORCs ----------


@dataclass(frozen=True)
class PlaneSettings:
    """How the Preisach plane of the identified model is discretised and regularised.

    Relays sit on the pairs (low, high) = (u_j, u_i), i > j, of a grid of `cells` + 1
    nodes over the calibrated log10 R range (so the narrowest relay is one cell wide): at
    the quantiles of the major loop's x (`spacing: quantile`, about uniform in temperature)
    or uniform in x. Chosen on 7 lab-spread design draws: 40 quantile cells gave a mean
    minor-loop RMS error of 0.13 um against 0.15 um for 24 uniform cells (the insulating
    side, where log10 R moves little per degree, otherwise gets one or two cells). The
    table r(x) is piecewise linear on `table_nodes` uniform nodes. Weights are fitted
    by least squares with a first-difference smoothness penalty between neighbouring cells
    (`smoothness`, relative to the data) and a small ridge; `nonnegative` bounds the
    weights at zero (NNLS: on the lab-spread design draws as accurate on the minor loops as
    signed weights, with a third of the relays; the table takes the precursor dip).
    """

    cells: int = 40
    table_nodes: int = 80
    smoothness: float = 1e-3
    ridge: float = 1e-5
    nonnegative: bool = True
    decimate: int = 4
    prune_um: float = 1e-4  # relays lighter than this are dropped from the model
    spacing: str = "quantile"  # or "uniform" in x (quantile: of the major loop's x)


def relay_states(x: np.ndarray, low: np.ndarray, high: np.ndarray, x_lo: float, x_hi: float,
                 rows: np.ndarray | None = None, chunk: int = 256) -> np.ndarray:
    """Relay states (0/1) along x, exactly as `PreisachEvaluator` runs them from a reset.

    x is clamped to [x_lo, x_hi] as the evaluator does; the first sample sets each relay
    by the fresh-start rule (between its thresholds: the state of the nearer one). Returns
    an array of shape (len(rows), len(low)) for the sample indices `rows` (default all).

    A relay is on where the last sample at or above its high threshold is later than the
    last one at or below its low threshold (a sample at both: on), and as it started where
    neither has happened since the first sample. Those last times are per threshold, not
    per relay: the plane's relays share a few dozen distinct thresholds, so the scans run
    over those and the relays compare their two thresholds' times (`chunk` relays at once).
    """
    xc = np.clip(np.asarray(x, dtype=float), x_lo, x_hi)
    n, m = len(xc), len(low)
    sel = np.arange(n) if rows is None else np.asarray(rows)
    out = np.zeros((len(sel), m))
    if n == 0 or m == 0:
        return out
    low = np.asarray(low, dtype=float)
    high = np.asarray(high, dtype=float)
    t = np.arange(n)[:, None]

    def last_time(thresholds: np.ndarray, above: bool) -> tuple[np.ndarray, np.ndarray]:
        """Per distinct threshold and wanted row: the last sample index >= 1 at or above
        (at or below) it, -1 if none; and each relay's column."""
        values, column = np.unique(thresholds, return_inverse=True)
        hit = xc[:, None] >= values if above else xc[:, None] <= values
        hit[0] = False  # the first sample is the fresh start
        return np.maximum.accumulate(np.where(hit, t, -1), axis=0)[sel], column

    last_on, on_col = last_time(high, True)
    last_off, off_col = last_time(low, False)
    x0 = xc[0]
    init = (x0 >= high) | ((x0 > low) & (high - x0 < x0 - low))
    for a in range(0, m, chunk):
        on = last_on[:, on_col[a:a + chunk]]
        off = last_off[:, off_col[a:a + chunk]]
        out[:, a:a + chunk] = np.where((on < 0) & (off < 0), init[None, a:a + chunk],
                                       on >= off)
    return out


def plane_relays(x_lo: float, x_hi: float, cells: int, samples: np.ndarray | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of every relay of the plane: node pairs u_j < u_i.

    Nodes uniform in x, or with `samples` (the major loop's x, swept at a constant rate in
    temperature) at their quantiles: about uniform in temperature, so the insulating side,
    where log10 R moves little per degree, gets as many cells as the transition.
    """
    if samples is None:
        u = np.linspace(x_lo, x_hi, cells + 1)
    else:
        u = np.quantile(np.clip(samples, x_lo, x_hi), np.linspace(0.0, 1.0, cells + 1))
        u[0], u[-1] = x_lo, x_hi
        u = np.maximum.accumulate(u)
        u = u[np.concatenate(([True], np.diff(u) > 1e-9))]
    n = len(u) - 1
    i, j = np.tril_indices(n + 1, -1)
    return u[j], u[i]



def fit_preisach_plane(
    recordings: list[tuple[np.ndarray, np.ndarray]],
    x_lo: float,
    x_hi: float,
    settings: PlaneSettings | None = None,
) -> PreisachParams:
    """Identify the table and the relay weights on (log10 R, deflection) recordings.

    Each recording is run from a reset, as the estimator runs a session; the model is
    linear in its parameters (table nodes and weights), so this is one regularised
    least-squares problem (bounded, if `nonnegative`). Only the recordings passed here
    are used: the calibration passes the major loop and the reversal curves, never the
    minor loops it validates on.
    """
    s = settings or PlaneSettings()
    samples = np.asarray(recordings[0][0], dtype=float) if s.spacing == "quantile" else None
    low, high = plane_relays(x_lo, x_hi, s.cells, samples)
    cells = len(np.unique(np.concatenate([low, high]))) - 1
    nodes = max(2, s.table_nodes)
    tstep = (x_hi - x_lo) / (nodes - 1)
    xs: list[np.ndarray] = []
    ys: list[np.ndarray] = []
    for x, y in recordings:
        x = np.asarray(x, dtype=float)
        rows = np.arange(0, len(x), max(1, s.decimate))
        feats = relay_states(x, low, high, x_lo, x_hi, rows)
        xs.append(np.hstack([hat_weights(np.clip(x[rows], x_lo, x_hi), x_lo, tstep, nodes),
                             feats]))
        ys.append(np.asarray(y, dtype=float)[rows])
    X = np.vstack(xs)
    Y = np.concatenate(ys)
    m = len(low)
    # smoothness: neighbouring cells of the plane, along high and along low
    index = -np.ones((cells + 1, cells + 1), dtype=int)
    ii, jj = np.tril_indices(cells + 1, -1)
    index[ii, jj] = np.arange(m)
    pairs = [(index[i, j], index[i + 1, j]) for i, j in zip(ii, jj, strict=True)
             if i + 1 <= cells]
    pairs += [(index[i, j], index[i, j + 1]) for i, j in zip(ii, jj, strict=True)
              if j + 1 < i]
    D = np.zeros((len(pairs), nodes + m))
    for r, (a, b) in enumerate(pairs):
        D[r, nodes + a], D[r, nodes + b] = 1.0, -1.0
    R = np.zeros((m, nodes + m))
    R[np.arange(m), nodes + np.arange(m)] = 1.0
    scale = math.sqrt(len(Y))
    A = np.vstack([X, scale * math.sqrt(s.smoothness) * D, scale * math.sqrt(s.ridge) * R])
    B = np.concatenate([Y, np.zeros(len(pairs) + m)])
    if s.nonnegative:
        # here: scipy.optimize costs 0.8 s at start-up, only a nonnegative fit needs it
        from scipy.optimize import lsq_linear

        # The same problem on the triangular factor of A (a few hundred rows, not thousands):
        # ||A p - B||^2 = ||R p - Q^T B||^2 + const, so the bounded solver works on R.
        q_f, r_f = np.linalg.qr(A, mode="reduced")
        lb = np.concatenate([np.full(nodes, -np.inf), np.zeros(m)])
        sol = lsq_linear(r_f, q_f.T @ B, bounds=(lb, np.full(nodes + m, np.inf)),
                         method="bvls").x
    else:
        sol, *_ = np.linalg.lstsq(A, B, rcond=None)
    w = sol[nodes:]
    keep = np.abs(w) >= s.prune_um
    return PreisachParams(float(x_lo), float(tstep), sol[:nodes], low[keep], high[keep],
                          w[keep])


# The temperature-history correction of the self-sensing Preisach model: the same plane on
# the RTD temperature, signed weights (the residual has both signs), coarse (12 cells over
# the calibrated span, 5-6 C each) and smoother than the model's own. Chosen on 5 lab-spread
# design draws (bench/sensing_select.py): 12 cells gave a median minor-loop RMS of 0.114 um
# against 0.125 um for 6 and 0.147 um without the correction.
TEMPERATURE_CORRECTION = PlaneSettings(cells=12, table_nodes=24, smoothness=1e-2, ridge=1e-3,
                                       nonnegative=False, spacing="uniform")


def fit_temperature_correction(recordings: list[tuple[np.ndarray, np.ndarray]],
                               settings: PlaneSettings = TEMPERATURE_CORRECTION
                               ) -> PreisachParams:
    """A Preisach operator on temperature fitted to the residual of the resistance model:
    `recordings` are (temperature_C, residual_um) of the training split, each run from a
    reset; the grid spans their temperatures."""
    t_lo = min(float(np.min(t)) for t, _ in recordings)
    t_hi = max(float(np.max(t)) for t, _ in recordings)
    return fit_preisach_plane(recordings, t_lo, t_hi, settings)


def run_evaluator(ev: PreisachEvaluator, x: np.ndarray) -> np.ndarray:
    """`ev`'s output along x from a reset, vectorised (equal to running `ev.update` per sample).

    For offline evaluation of whole recordings; the online estimator runs the evaluator.
    """
    table, low, high, weight, x0, step = ev.parameters()
    xc = np.clip(np.asarray(x, dtype=float), ev.x_lo, ev.x_hi)
    w = np.asarray(weight, dtype=float)
    hyst = np.zeros(len(xc))
    for a in range(0, len(w), 64):
        states = relay_states(xc, np.asarray(low[a:a + 64]), np.asarray(high[a:a + 64]),
                              ev.x_lo, ev.x_hi)
        hyst += states @ w[a:a + 64]
    nodes = np.asarray(table, dtype=float)
    last = len(nodes) - 1
    f = (xc - x0) / step
    i = np.minimum(f.astype(int), last - 1)
    r = nodes[i] + (f - i) * (nodes[i + 1] - nodes[i])
    return np.clip(r + hyst, ev.d_lo, ev.d_hi)
