"""Operating-point feedforward: u = u_ff(r) + K(e).

Eqs. (1)-(2) are incremental models about the transition, but holding, say,
35 um needs about -0.7 A of steady current (Table I). A law without integral
action produces that only through a standing error (Eq. (11)'s DC gain is
-0.055 A/um: ~13 um of error), so the static part is supplied open loop:

    r (um) --branch-average curve--> T (C) --inverse Peltier map--> u_ff (A)

The curve is the self-sensing calibration's branch-average deflection vs
temperature (monotone), given by the caller; the Peltier map is
`PeltierMapConfig` (Table I's fit for heating, a linear gain for cooling).
Both are composed once into a uniform table over the curve's deflection
range; a tick is one linear interpolation in Python floats. References
outside the curve's range hold its end values.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from vo2rig.control.base import NO_LIMITS, Law, LawOutput, Limits
from vo2rig.control.config import ControlConfig, PeltierMapConfig


class PeltierMap:
    """Static heater temperature vs current; negative current heats."""

    def __init__(self, cfg: PeltierMapConfig) -> None:
        self.cfg = cfg
        mags = np.linspace(0.0, cfg.max_current_A, 6001)
        self._mags = mags
        self._heat_T = self.temperature(-mags)  # increasing in |I|

    def temperature(self, current_A: float | np.ndarray) -> np.ndarray:
        c = self.cfg
        i = np.asarray(current_A, dtype=float)
        mag = np.abs(i)
        heat = c.ambient_C + c.heating_C_per_A * mag + c.heating_tanh_C * np.tanh(
            mag / c.heating_tanh_scale_A
        )
        cool = c.ambient_C - c.cooling_C_per_A * i
        return np.where(i < 0, heat, cool)

    def current(self, temperature_C: float | np.ndarray) -> np.ndarray:
        """The steady current for a heater temperature, clamped to +-max_current_A."""
        c = self.cfg
        t = np.asarray(temperature_C, dtype=float)
        heat = -np.interp(t, self._heat_T, self._mags)
        cool = np.minimum((c.ambient_C - t) / c.cooling_C_per_A, c.max_current_A)
        return np.where(t >= c.ambient_C, heat, cool)


class Feedforward:
    """u_ff(r) from a monotone deflection -> temperature curve and the Peltier map."""

    def __init__(
        self,
        deflection_um: Sequence[float],
        temperature_C: Sequence[float],
        peltier: PeltierMapConfig,
        grid_points: int = 513,
    ) -> None:
        y = np.asarray(deflection_um, dtype=float)
        t = np.asarray(temperature_C, dtype=float)
        if y.ndim != 1 or y.shape != t.shape or y.size < 2:
            raise ValueError("feedforward curve: deflection and temperature need equal length >= 2")
        if not (np.all(np.isfinite(y)) and np.all(np.isfinite(t))):
            raise ValueError("feedforward curve: non-finite values")
        if np.any(np.diff(y) <= 0):
            raise ValueError("feedforward curve: deflection must be strictly increasing")
        if np.any(np.diff(t) < 0):
            raise ValueError("feedforward curve: temperature must not decrease with deflection")
        self.peltier = PeltierMap(peltier)
        grid = np.linspace(y[0], y[-1], int(grid_points))
        table = self.peltier.current(np.interp(grid, y, t))
        self._y0 = float(y[0])
        self._y1 = float(y[-1])
        self._inv_h = (grid_points - 1) / (self._y1 - self._y0)
        self._last = int(grid_points) - 1
        self._table = [float(v) for v in table]
        self.range_um = (self._y0, self._y1)

    def __call__(self, reference_um: float) -> float:
        """u_ff in A for a reference deflection (allocation-free: Python floats)."""
        r = reference_um
        if not r > self._y0:  # also catches NaN: hold the low end
            return self._table[0]
        if r >= self._y1:
            return self._table[self._last]
        pos = (r - self._y0) * self._inv_h
        i = int(pos)
        if i >= self._last:
            return self._table[self._last]
        f = pos - i
        t = self._table
        return t[i] + f * (t[i + 1] - t[i])

    def describe(self) -> dict[str, Any]:
        return {
            "range_um": list(self.range_um),
            "grid_points": self._last + 1,
            "peltier": dataclasses.asdict(self.peltier.cfg),
        }


class FeedforwardLaw:
    """Wraps a feedback law: u = u_ff(r) + K(e), with the limits on the total.

    The inner law is built without limits; this wrapper limits the sum and
    reports `applied - u_ff` to the inner law, so its anti-windup sees the
    saturation of the total. The reference is recovered as r = e + y.
    """

    def __init__(
        self, inner: Law, ff: Feedforward, limits: Limits = NO_LIMITS, dt_s: float = 1.0
    ) -> None:
        self.inner = inner
        self.ff = ff
        self.name = inner.name
        self.limits = limits
        self._out = LawOutput(limits, dt_s)
        self._uff = 0.0

    def reset(self, u0_A: float = 0.0) -> None:
        self._out.reset(u0_A)

    def step(self, error_um: float, measurement_um: float) -> float:
        uff = self.ff(error_um + measurement_um)
        out = self._out
        if out.pending is not None:
            self.inner.reset(out.start() - uff)
        u = uff + self.inner.step(error_um, measurement_um)
        ul = out.limit(u)
        if ul != u:
            self.inner.applied(ul - uff)
        self._uff = uff
        return ul

    def applied(self, current_A: float) -> None:
        self.inner.applied(current_A - self._uff)
        self._out.applied(current_A)

    @property
    def last_feedforward_A(self) -> float:
        return self._uff

    def describe(self) -> dict[str, Any]:
        d = self.inner.describe()
        d["feedforward"] = self.ff.describe()
        d["limits"] = self.limits.describe()
        return d


def feedforward_from_config(
    cfg: ControlConfig, curve: tuple[Sequence[float], Sequence[float]] | None
) -> Feedforward:
    """The feedforward for `cfg`, from the caller's curve or the config's inline one."""
    ff = cfg.feedforward
    if curve is None:
        if ff.curve is None:
            raise ValueError(
                "feedforward is enabled but no branch-average curve was given "
                "(pass the calibration's curve, or set control.feedforward.curve)"
            )
        curve = (ff.curve.deflection_um, ff.curve.temperature_C)
    return Feedforward(curve[0], curve[1], ff.peltier, ff.grid_points)
