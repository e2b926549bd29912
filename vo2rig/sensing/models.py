"""Runtime evaluation of the two self-sensing models, one resistance sample at a time.

Both evaluators take x = log10(R / ohm), already checked finite by the caller,
and return a deflection in um. They run on the 8 Hz tick, so they use plain
Python floats and preallocated state only (no numpy, no per-call containers),
and neither extrapolates: x is clamped to the calibrated range and the output
to the calibrated deflection range.

- `PolynomialEvaluator`: the paper's model, d = p(x), evaluated with Horner's
  rule on numpy's mapped domain [-1, 1] so the coefficients stay well scaled.
- `PreisachEvaluator`: a single-valued table r(x) plus a Preisach operator on x
  made of weighted relays, d = r(x) + sum_k w_k s_k. A relay is on (s = 1)
  once x has risen to its upper threshold (the film cooled) and off once x has
  fallen to its lower one (the film heated); in between it keeps its state.
  That memory is what follows the residual hysteresis between the structural
  and the electronic transitions, including on minor loops.
"""

from __future__ import annotations

from collections.abc import Sequence


def _clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else (hi if v > hi else v)


class PolynomialEvaluator:
    """d = p(x) with p in numpy's scaled basis: t = off + scl * x, d = sum c_k t^k."""

    __slots__ = ("x_lo", "x_hi", "d_lo", "d_hi", "_off", "_scl", "_coef_rev")

    def __init__(
        self,
        coefficients: Sequence[float],
        domain: tuple[float, float],
        deflection_range_um: tuple[float, float],
    ) -> None:
        lo, hi = float(domain[0]), float(domain[1])
        if not hi > lo:
            raise ValueError(f"polynomial domain must be increasing, got [{lo}, {hi}]")
        self.x_lo, self.x_hi = lo, hi
        self.d_lo, self.d_hi = float(deflection_range_um[0]), float(deflection_range_um[1])
        # numpy's mapparms for window [-1, 1]
        self._off = -(lo + hi) / (hi - lo)
        self._scl = 2.0 / (hi - lo)
        self._coef_rev = tuple(float(c) for c in reversed(coefficients))

    def reset(self) -> None:
        """The polynomial has no state; present so both evaluators share one interface."""

    def update(self, x: float) -> float:
        x = _clamp(x, self.x_lo, self.x_hi)
        t = self._off + self._scl * x
        acc = 0.0
        for c in self._coef_rev:
            acc = acc * t + c
        return _clamp(acc, self.d_lo, self.d_hi)


class PreisachEvaluator:
    """Table r(x) on a uniform grid plus weighted relays on x; explicit state, `reset()`."""

    __slots__ = (
        "x_lo", "x_hi", "d_lo", "d_hi", "_x0", "_inv_step", "_last", "_table",
        "_low", "_high", "_weight", "_state", "_n", "_hyst", "_fresh",
    )

    def __init__(
        self,
        grid_start: float,
        grid_step: float,
        table_um: Sequence[float],
        relay_low: Sequence[float],
        relay_high: Sequence[float],
        relay_weight_um: Sequence[float],
        deflection_range_um: tuple[float, float],
    ) -> None:
        if len(table_um) < 2 or not grid_step > 0:
            raise ValueError("the table needs at least two nodes and a positive step")
        if not len(relay_low) == len(relay_high) == len(relay_weight_um):
            raise ValueError("relay threshold and weight lists differ in length")
        self._x0 = float(grid_start)
        self._inv_step = 1.0 / float(grid_step)
        self._last = len(table_um) - 1
        self._table = tuple(float(v) for v in table_um)
        self.x_lo = self._x0
        self.x_hi = self._x0 + self._last * float(grid_step)
        self.d_lo, self.d_hi = float(deflection_range_um[0]), float(deflection_range_um[1])
        self._low = tuple(float(v) for v in relay_low)
        self._high = tuple(float(v) for v in relay_high)
        self._weight = tuple(float(v) for v in relay_weight_um)
        self._n = len(self._low)
        self._state = [False] * self._n
        self._hyst = 0.0
        self._fresh = True

    def reset(self) -> None:
        """Forget the history; the next sample sets every relay from its position alone."""
        self._fresh = True

    def parameters(self) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...],
                                  tuple[float, ...], float, float]:
        """(table, relay lows, highs, weights, grid start, grid step) as the evaluator uses them
        (after any deadband widening): for the batch evaluation of a whole recording."""
        return (self._table, self._low, self._high, self._weight, self._x0,
                1.0 / self._inv_step)

    @property
    def hysteretic_um(self) -> float:
        """The relays' current contribution (diagnostics and fitting)."""
        return self._hyst

    def table(self, x: float) -> float:
        """The single-valued part r(x), linearly interpolated, clamped to the grid."""
        f = (_clamp(x, self.x_lo, self.x_hi) - self._x0) * self._inv_step
        i = int(f)
        if i >= self._last:
            i = self._last - 1
        t = self._table
        return t[i] + (f - i) * (t[i + 1] - t[i])

    def update(self, x: float) -> float:
        x = _clamp(x, self.x_lo, self.x_hi)
        low, high, weight, state = self._low, self._high, self._weight, self._state
        if self._fresh:
            # Unknown history: a relay between its thresholds takes the state of the
            # nearer one, which puts the output between the two major branches.
            self._fresh = False
            h = 0.0
            for k in range(self._n):
                on = x >= high[k] or (x > low[k] and high[k] - x < x - low[k])
                state[k] = on
                if on:
                    h += weight[k]
            self._hyst = h
        else:
            h = self._hyst
            for k in range(self._n):
                if state[k]:
                    if x <= low[k]:
                        state[k] = False
                        h -= weight[k]
                elif x >= high[k]:
                    state[k] = True
                    h += weight[k]
            self._hyst = h
        return _clamp(self.table(x) + h, self.d_lo, self.d_hi)
