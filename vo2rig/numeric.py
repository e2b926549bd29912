"""Numeric helpers shared by sibling packages that may not import each other (numpy only).

`control` (cascade's deflection-temperature hysteresis fit) and `sensing` (the self-sensing
Preisach fit) both regress on a piecewise-linear table; the layers keep them apart, so the
table's basis lives here, below both. So do the helpers that let the loop's tick be written
once for one rig (Python floats) and for N rigs (arrays with a leading rig axis). `plant` (the
simulated film) and `control` (the fitted model the cascade inverts) both evaluate a Preisach
operator: its Everett table, its interpolation and its memory rule are here too.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable
from typing import Any, TypeAlias, TypeVar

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


# -- one tick for one rig and for N ----------------------------------------------------------
# The loop's conversions, checks, limiter and laws are written once, over numbers that are a
# Python float (one rig, the daemon's tick) or an array with one entry per rig (the batch
# engine). Plain arithmetic and comparisons work on both; these few helpers are what does
# not: a choice, a clamp, a square root, and "any"/"all" of a condition. On floats they take
# the Python branch (a numpy call on a 1-element array costs about a microsecond, a tick
# has 8 Hz x a few dozen of them), on arrays the elementwise numpy form; both give the same
# bits for the same inputs.

Num: TypeAlias = "float | np.ndarray"
# a function of one number: float in, float out; array in, array out
N = TypeVar("N", float, np.ndarray)


def where(cond: Any, a: Any, b: Any) -> Any:
    """a where cond holds, else b (`a if cond else b` on Python bools)."""
    if cond is True:
        return a
    if cond is False:
        return b
    return np.where(cond, a, b)


def choose(cond: Any, a: tuple[Any, ...], b: tuple[Any, ...]) -> tuple[Any, ...]:
    """`where` over tuples of numbers: a where cond holds, else b (one call, not one each)."""
    if cond is True:
        return a
    if cond is False:
        return b
    return tuple(np.where(cond, x, y) for x, y in zip(a, b, strict=True))


def clip(v: Any, lo: Any, hi: Any) -> Any:
    """v clamped to [lo, hi]; NaN stays NaN (`lo if v < lo else hi if v > hi else v`)."""
    below = v < lo
    if below is True:
        return lo
    if below is False:
        return hi if v > hi else v
    return np.where(below, lo, np.where(v > hi, hi, v))


def clamp(v: Any, lo: Any, hi: Any) -> Any:
    """`clip` where lo <= hi holds (one numpy call on arrays: the same numbers)."""
    below = v < lo
    if below is True:
        return lo
    if below is False:
        return hi if v > hi else v
    return np.minimum(np.maximum(v, lo), hi)


def maximum(a: Any, b: Any) -> Any:
    """The larger of a and b, elementwise, as Python's `max(a, b)`: a unless b > a."""
    gt = b > a
    if gt is True:
        return b
    if gt is False:
        return a
    return np.where(gt, b, a)


def minimum(a: Any, b: Any) -> Any:
    """The smaller of a and b, elementwise, as Python's `min(a, b)`: a unless b < a."""
    lt = b < a
    if lt is True:
        return b
    if lt is False:
        return a
    return np.where(lt, b, a)


def to_int(v: Any) -> Any:
    """Truncated towards zero to an integer (`int(v)`; int64 on arrays)."""
    if isinstance(v, np.ndarray):
        return v.astype(np.int64)
    return int(v)


def take(table: Any, rows: Any, i: Any) -> Any:
    """table[i] for one rig (a sequence); table[rows, i] for N (one table row per rig)."""
    if rows is None:
        return table[i]
    return table[rows, i]


def sqrt(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return np.sqrt(v)
    return math.sqrt(v)


def log10(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return np.log10(v)
    return math.log10(v)


def any_(cond: Any) -> bool:
    """Whether cond holds anywhere (for one rig: whether it holds)."""
    if cond is True or cond is False:
        return cond
    return bool(np.any(cond))


def all_(cond: Any) -> bool:
    """Whether cond holds everywhere (for one rig: whether it holds)."""
    if cond is True or cond is False:
        return cond
    return bool(np.all(cond))


def count(cond: Any) -> int:
    """How many entries of cond hold (for one rig: 0 or 1)."""
    if cond is True or cond is False:
        return int(cond)
    return int(np.count_nonzero(cond))


def not_(cond: Any) -> Any:
    """The negation of cond (`not cond` on Python bools, `~cond` on boolean arrays)."""
    if cond is True:
        return False
    if cond is False:
        return True
    return ~cond


def isfinite(v: Any) -> Any:
    """Whether v is finite (`math.isfinite` on floats, elementwise on arrays)."""
    if isinstance(v, np.ndarray):
        return np.isfinite(v)
    return math.isfinite(v)


def as_num(v: Any) -> Any:
    """v as a Python float (one rig), or a float array (N rigs)."""
    if isinstance(v, np.ndarray):
        return v.astype(float)
    return float(v)


def table_at(table: Any, rows: Any, f: Any, last: Any) -> Any:
    """A uniform table's linear interpolation at the fractional node index f: the first
    node for f <= 0, the last for f >= last (`rows`: as `take`; `last` per rig for N)."""
    if not isinstance(f, np.ndarray):  # one rig: a sequence, Python numbers
        if f <= 0.0:
            return table[0]
        i = int(f)
        if i >= last:
            return table[last]
        return table[i] + (f - i) * (table[i + 1] - table[i])
    ii = np.where(f > 0.0, f, 0.0).astype(np.int64)
    above = ii >= last
    j = np.minimum(ii, last - 1)
    t0 = take(table, rows, j)
    inside = t0 + (f - j) * (take(table, rows, j + 1) - t0)
    return np.where(f <= 0.0, take(table, rows, 0), np.where(above, take(table, rows, last),
                                                              inside))


def bisect_right(table: Any, x: Any) -> Any:
    """The insertion point of x right of equal entries in the sorted table (a list for one
    rig, an array for N)."""
    if isinstance(x, np.ndarray):
        return np.searchsorted(table, x, side="right")
    return bisect.bisect_right(table, x)


def divide(a: Any, b: Any) -> Any:
    """a / b with IEEE results for a zero divisor (inf, -inf or NaN), on floats as on arrays."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.divide(a, b)
    try:
        return a / b
    except ZeroDivisionError:
        if a == 0.0 or a != a:
            return math.nan
        return math.copysign(math.inf, a) * math.copysign(1.0, b)
# -- Preisach hysteresis: the plant's operator and the controller's fitted model --------------
#
# Both keep the classical memory of alternating dominant extrema and evaluate the Everett
# function E(a, b) tabulated on a square threshold grid; `plant.preisach` and
# `control.hysteresis` may not import each other, so the three pieces live here.


def everett_table(mass: np.ndarray) -> np.ndarray:
    """E on the grid's nodes from the cell masses (n x n, alpha index by beta index).

    E[p][q] is the mass of the cells with alpha index < p and beta index >= q; the result
    has n + 1 nodes a side."""
    n = mass.shape[0]
    above = np.cumsum(mass[:, ::-1], axis=1)[:, ::-1]  # above[p, q] = sum of mass[p, q:]
    table = np.zeros((n + 1, n + 1))
    table[1:, :n] = np.cumsum(above, axis=0)
    return table


def everett_interpolator(table: np.ndarray, lo: float, step: float
                         ) -> Callable[[float, float], float]:
    """E(a, b) interpolated on `table` (nodes lo, lo + step, ...), clamped to the grid.

    Bilinear on the cells below the diagonal; a diagonal cell holds relays only on its
    lower triangle (b <= a), where E is linear, so E(x, x) = 0 exactly and the cell joins
    its neighbours' bilinear values on the shared edges. Python floats and nested lists, no
    numpy per call: it is evaluated many times a tick."""
    rows = table.tolist()
    last = len(rows) - 1

    def everett(a: float, b: float) -> float:
        fa = (a - lo) / step
        fb = (b - lo) / step
        fa = 0.0 if fa < 0.0 else (float(last) if fa > last else fa)
        fb = 0.0 if fb < 0.0 else (float(last) if fb > last else fb)
        i = int(fa)
        j = int(fb)
        if i >= last:
            i = last - 1
        if j >= last:
            j = last - 1
        wa = fa - i
        wb = fb - j
        if j >= i:
            return (wa - wb) * rows[i + 1][i] if j == i and wa > wb else 0.0
        r0 = rows[i]
        r1 = rows[i + 1]
        return (1.0 - wa) * ((1.0 - wb) * r0[j] + wb * r0[j + 1]) + wa * (
            (1.0 - wb) * r1[j] + wb * r1[j + 1])

    return everett


def everett_rows(tables: np.ndarray, rows: np.ndarray | None, lo: Any, step: Any,
                 last: Any, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """`everett_interpolator`'s E(a, b) over arrays, the same operations per element.

    One table (`rows` None: `tables` is (n + 1) x (n + 1), `lo`, `step`, `last` = n numbers),
    or one per rig (`tables` N x M x M, padded; `rows` = arange(N); `lo`, `step`, `last` per
    rig), with a and b one entry per rig (or any shape, for one table)."""
    fa = np.minimum(np.maximum((a - lo) / step, 0.0), last)
    fb = np.minimum(np.maximum((b - lo) / step, 0.0), last)
    below = last - 1
    i = np.minimum(fa.astype(np.int64), below)
    j = np.minimum(fb.astype(np.int64), below)
    wa = fa - i
    wb = fb - j
    side = tables.shape[-1]
    flat = tables.ravel()
    at = i * side + j
    if rows is not None:
        at += rows * (side * side)
    e00, e01 = flat[at], flat[at + 1]
    at += side
    e10, e11 = flat[at], flat[at + 1]
    ub = 1.0 - wb
    inside = (1.0 - wa) * (ub * e00 + wb * e01) + wa * (ub * e10 + wb * e11)
    # a diagonal cell (j == i): linear on its lower triangle, E[i + 1, i] at its corner
    at += i - j
    diagonal = np.where((j == i) & (wa > wb), (wa - wb) * flat[at], 0.0)
    return np.where(j >= i, diagonal, inside)


def preisach_update(stack: list[float], u: float) -> None:
    """Move the input to u: the wiping-out rule on a memory of alternating extrema, in place.

    stack = [M1, m1, M2, m2, ...] from negative saturation; an odd length means the last
    segment rises (stack[-1] is its running maximum), an even one that it falls."""
    st = stack
    if len(st) % 2 == 1:
        if u >= st[-1]:
            st[-1] = u
            while len(st) >= 3 and u >= st[-3]:
                del st[-3:-1]
        else:
            st.append(u)
            while len(st) >= 4 and u <= st[-3]:
                del st[-3:-1]
    else:
        if u <= st[-1]:
            st[-1] = u
            while len(st) >= 4 and u <= st[-3]:
                del st[-3:-1]
        else:
            st.append(u)
            while len(st) >= 3 and u >= st[-3]:
                del st[-3:-1]
