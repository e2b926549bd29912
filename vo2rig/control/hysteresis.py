"""Deflection against temperature with memory: a fitted Preisach model and its online inverse.

The model is y = f(T) + P[T](t): a single-valued part f (a piecewise-linear
table on a coarse temperature grid) plus a Preisach operator P on the heater
temperature, whose density is piecewise constant on square cells of a grid of
thresholds (alpha >= beta). Both are linear in their parameters, so they are
fitted together by regularised least squares on calibration recordings: the
major loop and first-order reversal curves (FORCs), where each descent from a
reversal temperature alpha traces E(alpha, beta) for every beta below it. The
cell masses are signed: the film's precursor dip before the main rise is a
hysteretic *negative* contribution, which a positive density cannot give.

Evaluation is the classical one (as in `vo2rig.plant.preisach`, which this
layer cannot import): a memory of alternating dominant extrema, wiped out by
larger excursions, and the Everett function E(a, b) tabulated on the threshold
grid and interpolated bilinearly (the diagonal cells linearly). The inverse is
a search along the input from the present one: given the memory and a wanted
deflection, step the temperature out in the direction that moves the output
towards it, with growing steps, until the output passes it, then bisect. So a
reversal of the wanted deflection moves the temperature across the hysteresis
gap at once, instead of waiting for a feedback loop to wind through it.

The memory keeps the running sums of the Preisach operator's terms (`_Memory`), so
a trial input costs one interpolation of E whatever the memory's depth, with the
same additions in the same order as summing the whole memory. For one model
everything a tick touches is Python floats and lists; `HysteresisModel.stack`
makes N models of their own parameters one over arrays (the memories padded,
`_Memories`; the inverse searched per model with masks), the same numbers per
model.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from vo2rig.numeric import (
    all_,
    any_,
    as_num,
    choose,
    clamp,
    clip,
    everett_interpolator,
    everett_rows,
    everett_table,
    hat_weights,
    isfinite,
    not_,
    preisach_update,
    table_at,
    where,
)


@dataclass(frozen=True)
class HysteresisParams:
    """The fitted numbers: threshold grid, cell masses (lower triangle, row-major), table f."""

    grid_start_C: float
    grid_step_C: float
    cells: int
    masses_um: tuple[float, ...]  # cells (cells + 1) / 2 values: (i, j) with j <= i, by rows
    table_start_C: float
    table_step_C: float
    table_um: tuple[float, ...]

    def __post_init__(self) -> None:
        if self.cells < 1 or len(self.masses_um) != self.cells * (self.cells + 1) // 2:
            raise ValueError(f"hysteresis model: expected {self.cells * (self.cells + 1) // 2} "
                             f"cell masses for {self.cells} cells, got {len(self.masses_um)}")
        if len(self.table_um) < 2 or not self.table_step_C > 0 or not self.grid_step_C > 0:
            raise ValueError("hysteresis model: the table needs two nodes and positive steps")

    @property
    def grid_end_C(self) -> float:
        return self.grid_start_C + self.cells * self.grid_step_C

    def mass_matrix(self) -> np.ndarray:
        m = np.zeros((self.cells, self.cells))
        m[np.tril_indices(self.cells)] = np.asarray(self.masses_um, dtype=float)
        return m


class _Memory:
    """One model's memory: its alternating extrema [M1, m1, M2, ...] (`entries`, from
    negative saturation at `lo`) and the running sums of the Preisach operator's terms in
    order (`sums[k]`: the terms of the entries before k; `sums[len(entries)]` the whole).

    Entry k's term is +E(M_k, m_{k-1}) for a maximum, -E(M_{k-1}, m_k) for a minimum: it
    depends on entries k - 1 and k alone, so a move of the input that keeps the first k
    entries (the wiping-out rule keeps a prefix, then sets one entry) keeps sums[:k + 1],
    and the output is that sum plus one term: the same additions in the same order as
    summing the whole memory term by term."""

    __slots__ = ("entries", "sums", "lo")

    def __init__(self, lo: float) -> None:
        self.lo = lo
        self.entries: list[float] = [lo]
        self.sums: list[float] = [0.0, 0.0]

    def probe(self, u: float) -> tuple[int, float, float, float, float]:
        """Where u goes (the wiping-out rule, `numeric.preisach_update`): the entry k it
        sets (the ones before stay), the sum of their terms, and its term as sign E(a, b)."""
        st = self.entries
        n = len(st)
        if (u >= st[-1]) if n % 2 else (u > st[-1]):  # a maximum: wipes those below it
            k = n - 1 if n % 2 else n
            while k >= 2 and u >= st[k - 2]:
                k -= 2
            return k, self.sums[k], u, (st[k - 1] if k else self.lo), 1.0
        k = n if n % 2 else n - 1  # a minimum: wipes those above it
        while k >= 3 and u <= st[k - 2]:
            k -= 2
        return k, self.sums[k], st[k - 1], u, -1.0

    def commit(self, k: Any, u: float, total: float, mask: Any = None) -> None:
        """Entry k set to u, the entries after it gone; `total` the sum up to its term."""
        del self.entries[k:]
        self.entries.append(u)
        del self.sums[k + 1:]
        self.sums.append(total)

    def reset(self, u: Any) -> None:
        self.entries = [u]
        self.sums = [0.0, 0.0]

    def whole(self) -> Any:
        return self.sums[-1]


class _Memories:
    """`_Memory` for N models at once: the entries padded to a common depth (N x D, the
    entries past each model's `n` unused), the running sums N x (D + 1). `probe` finds the
    same entry per model as `_Memory.probe` (the maxima decrease and the minima increase
    along a memory, so the first one from the front that u wipes is the last one the tail
    scan reaches); the depth grows (doubling) when a memory needs it."""

    def __init__(self, lo: np.ndarray, depth: int = 16) -> None:
        n = len(lo)
        self.lo = lo
        self.rows = np.arange(n)
        self.n = np.ones(n, dtype=np.int64)
        self.entries = np.zeros((n, depth))
        self.entries[:, 0] = lo
        # before[:, k] = entries[:, k - 1], lo at k = 0: the other end of entry k's term
        self.before = np.zeros((n, depth))
        self.before[:, 0] = lo
        self.before[:, 1] = lo
        self.last = lo.copy()  # entries[rows, n - 1]
        self.sums = np.zeros((n, depth + 1))
        self._shape(depth)

    def _shape(self, depth: int) -> None:
        cols = np.arange(depth)
        self._cols = cols[None, :]
        self._even = (cols % 2 == 0)[None, :]
        self._flat_rows = self.rows * depth
        self._flat_sums = self.rows * (depth + 1)
        self._masks()

    def _masks(self) -> None:
        """Per model, the entries a maximum (`_up`) or a minimum (`_down`) may wipe, the
        column past the last entry (`_end`: where a new entry goes), and whether the last
        segment rises (`_odd`: an odd number of entries)."""
        n = self.n[:, None]
        inside = self._cols < n
        self._end = self._cols == n
        self._up = inside & self._even
        self._down = inside & ~self._even
        self._odd = self.n % 2 == 1

    def _grow(self) -> None:
        depth = 2 * self.entries.shape[1]
        rows = len(self.rows)
        old = self.entries.shape[1]
        entries, before = np.zeros((rows, depth)), np.zeros((rows, depth))
        entries[:, :old] = self.entries
        before[:, :old] = self.before
        sums = np.zeros((rows, depth + 1))
        sums[:, :old + 1] = self.sums
        self.entries, self.before, self.sums = entries, before, sums
        self._shape(depth)

    def probe(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                            np.ndarray]:
        up = np.where(self._odd, u >= self.last, u > self.last)
        # a maximum wipes the maxima at or below it, a minimum the minima at or above it
        uc = u[:, None]
        wiped = np.where(up[:, None], self._up & (self.entries <= uc),
                         self._down & (self.entries >= uc))
        k = (wiped | self._end).argmax(axis=1)
        before = self.before.ravel()[self._flat_rows + k]
        return (k, self.sums.ravel()[self._flat_sums + k], np.where(up, u, before),
                np.where(up, before, u), np.where(up, 1.0, -1.0))

    def commit(self, k: np.ndarray, u: np.ndarray, total: np.ndarray,
               mask: np.ndarray | None = None) -> None:
        if int(k.max()) + 1 >= self.entries.shape[1]:
            self._grow()
        rows = self.rows if mask is None else self.rows[mask]
        if mask is not None:
            k, u, total = k[mask], u[mask], total[mask]
        self.entries[rows, k] = u
        self.before[rows, k + 1] = u
        self.sums[rows, k + 1] = total
        self.n[rows] = k + 1
        self.last[rows] = u
        self._masks()

    def reset(self, u: np.ndarray) -> None:
        self.n[:] = 1
        self.entries[:, 0] = u
        self.before[:, 1] = u
        self.last[:] = u
        self.sums[:, :2] = 0.0
        self._masks()

    def whole(self) -> np.ndarray:
        return self.sums.ravel()[self._flat_sums + self.n]


class HysteresisModel:
    """y = f(T) + P[T] with memory; `output`, `update`, `trial`, `inverse` (module doc).

    One model (Python floats: what the loop's tick touches allocates no arrays) or, from
    `stack(models)`, N models of their own parameters at once (arrays with one entry per
    model): the same methods, the same numbers per model."""

    def __init__(self, params: HysteresisParams) -> None:
        self.params = params
        n = params.cells
        table = everett_table(params.mass_matrix())
        self._table = table
        # E(a, b), an attribute (not a method): called many times per inverse
        self.everett: Callable[[Any, Any], Any] = everett_interpolator(
            table, params.grid_start_C, params.grid_step_C)
        self.lo: Any = params.grid_start_C
        self.hi: Any = params.grid_end_C
        self._h: Any = params.grid_step_C
        self._n: Any = n
        self._f0: Any = params.table_start_C
        self._fih: Any = 1.0 / params.table_step_C
        self._f: Any = [float(v) for v in params.table_um]
        self._flast: Any = len(self._f) - 1
        self._rows: Any = None  # one model; for N, the row of each model's tables
        # the inverse searches the table's whole range; the Preisach part saturates outside
        # its threshold grid
        self.t_min: Any = min(self._f0, self.lo)
        self.t_max: Any = max(self._f0 + self._flast * params.table_step_C, self.hi)
        self.memory: Any = _Memory(self.lo)
        self.input_C: Any = self.lo
        self.reset(self.lo)

    @classmethod
    def stack(cls, models: Sequence[HysteresisModel]) -> HysteresisModel:
        """N models (each its own parameters) as one over arrays, each reset to its grid's
        start: the tables padded to the largest (a model reads only its own part)."""
        new = object.__new__(cls)
        new.params = models[0].params
        count = len(models)

        def per(name: str, dtype: Any = float) -> np.ndarray:
            return np.array([getattr(m, name) for m in models], dtype=dtype)

        size = max(m._table.shape[0] for m in models)
        tables = np.zeros((count, size, size))
        for i, m in enumerate(models):
            tables[i, :m._table.shape[0], :m._table.shape[1]] = m._table
        new._table = tables
        rows = np.arange(count)
        new._rows = rows
        new.lo, new.hi, new._h = per("lo"), per("hi"), per("_h")
        new._n = per("_n", np.int64)
        new._f0, new._fih = per("_f0"), per("_fih")
        new._flast = per("_flast", np.int64)
        width = max(len(m._f) for m in models)
        f = np.zeros((count, width))
        for i, m in enumerate(models):
            f[i, :len(m._f)] = m._f
        new._f = f
        new.t_min, new.t_max = per("t_min"), per("t_max")
        lo, h, last = new.lo, new._h, new._n

        def everett(a: np.ndarray, b: np.ndarray) -> np.ndarray:
            return everett_rows(tables, rows, lo, h, last, a, b)

        new.everett = everett
        new.memory = _Memories(new.lo.copy())
        new.input_C = new.lo.copy()
        new.reset(new.lo.copy())
        return new

    # -- evaluation ------------------------------------------------------------------------
    def single_valued(self, t: Any) -> Any:
        return table_at(self._f, self._rows, (t - self._f0) * self._fih, self._flast)

    def everett_array(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """`everett` per element of a and b (the same operations, so the same numbers)."""
        return everett_rows(self._table, None, self.lo, self._h, self._n, a, b)

    def single_valued_array(self, t: np.ndarray) -> np.ndarray:
        """`single_valued` per element of t (the same operations)."""
        f = (t - self._f0) * self._fih
        i = np.clip(np.where(f > 0.0, f, 0.0).astype(np.int64), 0, self._flast - 1)
        nodes = np.asarray(self._f)
        inside = nodes[i] + (f - i) * (nodes[i + 1] - nodes[i])
        whole = np.where(f > 0.0, f, 0.0).astype(np.int64)
        return np.where(f <= 0.0, nodes[0], np.where(whole >= self._flast,
                                                     nodes[self._flast], inside))

    def _sum(self, stack: Sequence[float], terms: int | None = None) -> float:
        """The first `terms` terms (default all: one per memory entry) of the Preisach sum
        over a memory `stack` (one model), in order."""
        total = 0.0
        prev_min = self.lo
        n = len(stack)
        todo = n if terms is None else terms
        for k in range(0, n, 2):
            if todo <= 0:
                break
            peak = stack[k]
            total += self.everett(peak, prev_min)
            if k + 1 < n and todo > 1:
                prev_min = stack[k + 1]
                total -= self.everett(peak, prev_min)
            todo -= 2
        return total

    def _clip(self, u: Any) -> Any:
        return clip(u, self.lo, self.hi)

    def clip_input(self, u: Any) -> Any:
        """u as the Preisach memory holds it (clipped to the threshold grid)."""
        return self._clip(u)

    @property
    def stack_entries(self) -> list[float]:
        """The memory's extrema (one model)."""
        return list(self.memory.entries)

    def output(self) -> Any:
        """The model's deflection for the present memory (um)."""
        return self.single_valued(self.input_C) + self.memory.whole()

    def _moved(self, u: Any) -> tuple[Any, Any, Any]:
        """(entry, sum before it, sum with it) if the Preisach input moved to u."""
        k, partial, a, b, sign = self.memory.probe(u)
        return k, partial, partial + sign * self.everett(a, b)

    def trial(self, u: Any) -> Any:
        """The output if the input moved to u now (the memory is left as it is)."""
        u = clamp(u, self.t_min, self.t_max)
        k, partial, a, b, sign = self.memory.probe(clamp(u, self.lo, self.hi))
        return table_at(self._f, self._rows, (u - self._f0) * self._fih, self._flast) + (
            partial + sign * self.everett(a, b))  # single_valued(u) + the Preisach part

    # -- state -----------------------------------------------------------------------------
    def reset(self, temperature_C: Any) -> None:
        """Forget the history: cold (negative saturation), then warmed to the temperature."""
        t = as_num(temperature_C)
        t = where(t > self.t_min, clip(t, self.t_min, self.t_max), self.t_min)
        u = self._clip(t)
        self.memory.reset(u)
        k, _, total = self._moved(u)
        self.memory.commit(k, u, total)
        self.input_C = t

    def update(self, temperature_C: Any) -> Any:
        """Move the input to the temperature (a non-finite one leaves the model as it is)."""
        t = as_num(temperature_C)
        ok = isfinite(t)
        if ok is False:
            return self.output()
        t = clamp(where(ok, t, self.input_C), self.t_min, self.t_max)
        self.input_C = t
        u = clamp(t, self.lo, self.hi)
        k, partial, a, b, sign = self.memory.probe(u)
        total = partial + sign * self.everett(a, b)
        self.memory.commit(k, u, total)
        # output(): the single-valued part plus the whole sum, which is `total`
        return table_at(self._f, self._rows, (t - self._f0) * self._fih, self._flast) + total

    # -- inverse ---------------------------------------------------------------------------
    def inverse(self, target_um: Any, *, first_step_C: float = 0.05, max_step_C: float = 2.0,
                bisections: int = 14, search: Any = True, output: Any = None) -> Any:
        """The temperature, from the present input, at which the output reaches target_um.

        The deflection rises with temperature overall, so the search heats for a larger
        target and cools for a smaller one: steps out with doubling steps (at most
        `max_step_C`, so a local dip is not jumped over) until the output passes the
        target (or the range ends: then the end), then bisects the last step. The memory
        is not changed; call `update` with the temperature that is applied. For N models
        each searches on its own (the ones found wait for the others, unchanged); where
        `search` is false the present input is returned without a search. `output`: the
        present output when the caller has it (`update` returned it): the same number as
        `trial` at the present input.
        """
        u0 = self.input_C
        y0 = self.trial(u0) if output is None else output
        go = search & isfinite(target_um) & (target_um != y0)
        if not any_(go):
            return u0
        direction = where(target_um > y0, 1.0, -1.0)
        t_max, t_min = self.t_max, self.t_min
        lo_u, lo_y = u0, y0
        u = u0
        ended: Any = False
        searching = go
        step = first_step_C
        while True:
            # (from within the range a step meets only the end it goes towards)
            u = where(searching, clamp(lo_u + direction * step, t_min, t_max), u)
            y = self.trial(u)
            missed = not_((y - target_um) * (lo_y - target_um) <= 0.0)  # not passed yet
            at_end = missed & ((u == t_max) | (u == t_min))
            ended = ended | (searching & at_end)
            moving = searching & missed & not_(at_end)
            if not any_(moving):
                break
            lo_u, lo_y = choose(moving, (u, y), (lo_u, lo_y))
            searching = moving
            step = min(2.0 * step, max_step_C)
        if all_(ended | not_(go)):
            return where(go, u, u0)
        a, ya, b = lo_u, lo_y, u
        for _ in range(bisections):
            m = 0.5 * (a + b)
            ym = self.trial(m)
            keep = (ym - target_um) * (ya - target_um) <= 0.0
            a, ya, b = choose(keep, (a, ya, m), (m, ym, b))
        return where(go, where(ended, u, 0.5 * (a + b)), u0)


# -- identification -------------------------------------------------------------------------


def _features(temperature_C: np.ndarray, lo: float, h: float, n: int,
              step: int = 1) -> np.ndarray:
    """Per sample, the Preisach cell weights (lower triangle, row-major) for the memory.

    The output of the cell masses m is features @ m; the memory starts from negative
    saturation at the first sample (the recordings start cold). Rows are the samples 0,
    step, 2 step, ... (the memory follows every sample).

    A sample's weights are a signed sum of `overlap(peak, valley)` terms over its memory
    [M1, m1, M2, ...]: + (M1, lo) - (M1, m1) + (M2, m1) - ...; every term but the last
    depends on the memory's prefix alone, which stays the same while the memory's length
    does. So the partial sum is formed once per distinct prefix, and the last terms of all
    rows as one array. The sums are formed in the same order as term by term, so the
    values are exactly the same.
    """
    edges = lo + h * np.arange(n + 1)
    left, right = edges[:-1], edges[1:]
    ti, tj = np.tril_indices(n)
    diag = np.flatnonzero(ti == tj)
    cols = ti[diag]

    def overlap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Weights of the cells with alpha <= a and beta >= b, per row of a, b (K or 1)."""
        fa = np.clip((a[:, None] - left) / h, 0.0, 1.0)
        fb = np.clip((right - b[:, None]) / h, 0.0, 1.0)
        v = fa[:, ti] * fb[:, tj]
        v[:, diag] = np.maximum(0.0, fa[:, cols] + fb[:, cols] - 1.0)
        return v

    def partial(stack: list[float]) -> np.ndarray:
        """The sum of every term but the last, for a memory with this prefix."""
        acc = np.zeros(len(ti))
        prev_min = lo
        last = len(stack) - 1
        for i in range(0, len(stack), 2):
            if i == last:
                break
            acc += overlap(np.array([stack[i]]), np.array([prev_min]))[0]
            if i + 1 == last:
                break
            prev_min = stack[i + 1]
            acc -= overlap(np.array([stack[i]]), np.array([prev_min]))[0]
        return acc

    temps = np.clip(temperature_C, lo, lo + n * h).tolist()
    count = len(range(0, len(temps), step))
    prefixes: dict[tuple[float, ...], int] = {}  # a memory's entries but the last -> index
    partials: list[np.ndarray] = []
    which = np.empty(count, dtype=np.int64)
    a_in = np.empty(count)  # the last term's peak and valley per row
    b_in = np.empty(count)
    rising = np.empty(count, dtype=bool)
    stack: list[float] = []
    row = 0
    for k, t in enumerate(temps):
        if not stack:
            stack.append(t)
        else:
            preisach_update(stack, t)
        if k % step:
            continue
        key = tuple(stack[:-1])
        index = prefixes.get(key)
        if index is None:
            index = prefixes[key] = len(partials)
            partials.append(partial(stack))
        which[row] = index
        if len(stack) % 2:  # rising: + overlap(the last peak, the valley before)
            a_in[row], b_in[row] = stack[-1], stack[-2] if len(stack) > 1 else lo
            rising[row] = True
        else:  # falling: - overlap(the last peak, the last valley)
            a_in[row], b_in[row] = stack[-2], stack[-1]
            rising[row] = False
        row += 1
    out = np.empty((count, len(ti)))
    table = np.array(partials).reshape(len(partials), len(ti))
    for r0 in range(0, count, 2048):
        r1 = min(count, r0 + 2048)
        acc = table[which[r0:r1]]
        last = overlap(a_in[r0:r1], b_in[r0:r1])
        out[r0:r1] = np.where(rising[r0:r1, None], acc + last, acc - last)
    return out


@dataclass(frozen=True)
class FitSettings:
    grid_step_C: float = 1.0
    table_step_C: float = 2.0
    smoothness: float = 3e-4  # weight of the cell-to-cell differences, relative to the data
    ridge: float = 1e-4
    decimate: int = 8  # fit on every n-th sample
    margin_C: float = 4.0  # the threshold grid: where the major loop is open, widened by this
    open_um: float = 0.5  # "open": heating and cooling branches this far apart
    # minor loops start flat: at every threshold of the grid, the output's change over the
    # first `reversal_C` after a reversal (from the major loop's heating branch down, and
    # from its cooling branch up) is pulled towards zero with this weight (relative to the
    # data); 0 leaves the split between the table and the diagonal cells to the ridge
    reversal_weight: float = 0.3
    reversal_C: float = 1.0


def hysteretic_range(temperature_C: np.ndarray, deflection_um: np.ndarray,
                     margin_C: float = 4.0, open_um: float = 0.5) -> tuple[float, float]:
    """The temperatures where a major-loop recording's branches differ, widened by margin_C.

    Heating and cooling are split at the top; each is averaged on a 0.5 C grid. Outside
    this range the Preisach part is saturated and the single-valued table does the rest.
    """
    t = np.asarray(temperature_C, float)
    y = np.asarray(deflection_um, float)
    top = int(np.argmax(t))
    grid = np.arange(math.floor(t.min()), math.ceil(t.max()) + 0.5, 0.5)

    def branch(sel: slice) -> np.ndarray:
        idx = np.clip(np.searchsorted(grid, t[sel]), 0, len(grid) - 1)
        cnt = np.bincount(idx, minlength=len(grid))
        tot = np.bincount(idx, weights=y[sel], minlength=len(grid))
        with np.errstate(invalid="ignore", divide="ignore"):
            return tot / cnt

    gap = np.abs(branch(slice(0, top + 1)) - branch(slice(top, len(t))))
    open_ = np.flatnonzero(np.isfinite(gap) & (gap > open_um))
    if len(open_) == 0:
        return float(grid[0]), float(grid[-1])
    lo = math.floor(float(grid[open_[0]]) - margin_C)
    hi = math.ceil(float(grid[open_[-1]]) + margin_C)
    return float(lo), float(hi)


def fit_hysteresis(recordings: Sequence[tuple[np.ndarray, np.ndarray]],
                   settings: FitSettings | None = None) -> HysteresisParams:
    """Least-squares fit of f and the cell masses on (temperature, deflection) recordings.

    Each recording is fitted from negative saturation at its first sample (it starts
    cold, below every reversal). Regularisation: first differences of neighbouring
    cells along alpha and along beta (the density is smooth), and a small ridge.
    """
    s = settings or FitSettings()
    temps = np.concatenate([np.asarray(t, float) for t, _ in recordings])
    t_lo = math.floor(float(np.min(temps)))
    t_hi = math.ceil(float(np.max(temps)))
    lo, hi = hysteretic_range(recordings[0][0], recordings[0][1], s.margin_C)
    lo, hi = max(lo, t_lo), min(hi, t_hi)
    h = s.grid_step_C
    n = max(1, int(math.ceil((hi - lo) / h)))
    nodes = max(2, int(math.ceil((t_hi - t_lo) / s.table_step_C)) + 1)
    tstep = (t_hi - t_lo) / (nodes - 1)
    blocks_x: list[np.ndarray] = []
    blocks_y: list[np.ndarray] = []
    for t, y in recordings:
        t = np.asarray(t, float)
        y = np.asarray(y, float)
        feats = _features(t, lo, h, n, s.decimate)
        ts = t[:: s.decimate]
        blocks_x.append(np.hstack([hat_weights(ts, t_lo, tstep, nodes), feats]))
        blocks_y.append(y[:: s.decimate])
    X = np.vstack(blocks_x)
    Y = np.concatenate(blocks_y)
    if s.reversal_weight > 0:
        X, Y = _with_reversal_rows(X, Y, s, lo, h, n, t_lo, t_hi, tstep, nodes)
    m = X.shape[1] - nodes
    tri = np.tril_indices(n)
    index = -np.ones((n, n), dtype=int)
    index[tri] = np.arange(m)
    pairs = []
    for i, j in zip(*tri, strict=True):
        if i + 1 < n and index[i + 1, j] >= 0:
            pairs.append((index[i, j], index[i + 1, j]))
        if j + 1 <= i:
            pairs.append((index[i, j], index[i, j + 1]))
    scale = math.sqrt(len(Y))
    D = np.zeros((len(pairs), X.shape[1]))
    for r, (a, b) in enumerate(pairs):
        D[r, nodes + a] = 1.0
        D[r, nodes + b] = -1.0
    R = np.zeros((m, X.shape[1]))
    R[np.arange(m), nodes + np.arange(m)] = 1.0
    A = np.vstack([X, scale * math.sqrt(s.smoothness) * D, scale * math.sqrt(s.ridge) * R])
    B = np.concatenate([Y, np.zeros(len(pairs) + m)])
    sol, *_ = np.linalg.lstsq(A, B, rcond=None)
    return HysteresisParams(
        grid_start_C=float(lo), grid_step_C=float(h), cells=n,
        masses_um=tuple(float(v) for v in sol[nodes:]),
        table_start_C=float(t_lo), table_step_C=float(tstep),
        table_um=tuple(float(v) for v in sol[:nodes]),
    )


def _with_reversal_rows(X: np.ndarray, Y: np.ndarray, s: FitSettings, lo: float, h: float,
                        n: int, t_lo: float, t_hi: float, tstep: float,
                        nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """X, Y with the rows of FitSettings.reversal_weight: zero change just after reversals."""
    rows = []
    d = s.reversal_C
    for k in range(1, n):
        a = lo + k * h
        for path in ([t_lo, a, a - d], [t_lo, t_hi, a, a + d]):
            tt = np.array(path, float)
            f = np.hstack([hat_weights(tt, t_lo, tstep, nodes), _features(tt, lo, h, n)])
            rows.append(f[-1] - f[-2])
    w = math.sqrt(s.reversal_weight * len(Y) / max(1, len(rows)))
    R = w * np.array(rows)
    return np.vstack([X, R]), np.concatenate([Y, np.zeros(len(rows))])


def run_model(params: HysteresisParams, temperature_C: np.ndarray) -> np.ndarray:
    """The model's output along a temperature recording, from negative saturation.

    The same numbers as `HysteresisModel.reset(t[0])` then `update(t_k)` per sample: the
    Preisach sum's terms but the last once per distinct prefix of the memory (as
    `_features` does), the last terms and the single-valued table as arrays, with the same
    operations in the same order.
    """
    model = HysteresisModel(params)
    t = np.asarray(temperature_C, float)
    if len(t) == 0:
        return np.zeros(0)
    model.reset(float(t[0]))
    stack = [model._clip(model.input_C)]  # the model's memory, as `update` keeps it
    inputs = np.empty(len(t))
    partial = np.empty(len(t))
    a_in = np.empty(len(t))  # the last term's peak and valley per sample
    b_in = np.empty(len(t))
    rising = np.empty(len(t), dtype=bool)
    partials: dict[tuple[float, ...], float] = {}
    for k, v in enumerate(t.tolist()):
        if math.isfinite(v):  # as `update`: a non-finite input leaves the model as it is
            u = model.t_min if v < model.t_min else (model.t_max if v > model.t_max else v)
            model.input_C = u
            preisach_update(stack, model._clip(u))
        inputs[k] = model.input_C
        key = tuple(stack[:-1])
        p = partials.get(key)
        if p is None:
            p = partials[key] = model._sum(stack, len(stack) - 1)
        partial[k] = p
        if len(stack) % 2:  # rising: + E(the last peak, the valley before)
            a_in[k], b_in[k] = stack[-1], stack[-2] if len(stack) > 1 else model.lo
            rising[k] = True
        else:  # falling: - E(the last peak, the last valley)
            a_in[k], b_in[k] = stack[-2], stack[-1]
            rising[k] = False
    last = model.everett_array(a_in, b_in)
    hyst = np.where(rising, partial + last, partial - last)
    return model.single_valued_array(inputs) + hyst
