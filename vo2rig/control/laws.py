"""Run-time control laws: what the 8 Hz loop calls every tick.

The interface (`Law`), the limits and the output bookkeeping every law shares
(`LawOutput`: bumpless start, clamp and slew limit, last command) are in
`vo2rig.control.base`. Every law here takes the tracking error e = reference -
self-sensed deflection (um) and the self-sensed deflection itself, and returns
the Peltier current command in A *as applied to the rig* (negative heats; see
`conventions`). All coefficients are computed at construction; `step` and
`applied` do a fixed number of float operations and allocate no arrays. The same
`step` and `applied` run N laws at once on the instance `stack(laws)` returns
(coefficients and states as arrays with one entry per rig; see `base`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import scipy.linalg as sla

from vo2rig.control.base import NO_LIMITS, Law, LawOutput, Limits, uniform
from vo2rig.control.conventions import PLANT_SIGN
from vo2rig.control.lti import DiscreteController, runtime_realisation
from vo2rig.numeric import any_, where

__all__ = ["NO_LIMITS", "Law", "LawOutput", "Limits", "PidLaw", "StateSpaceLaw"]


def _aw_gain(A: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Observer gain L with A - L C stable: the state then tracks the applied current.

    From the steady-state Kalman filter with unit state and output weights (the
    realisation is balanced, so "unit" is meaningful). Only modes the output
    sees can be steered; the others are left alone, which is fine as long as
    they are stable (they are: only a saturation-time disturbance reaches them).
    """
    n = A.shape[0]
    if n == 0 or not np.any(C):
        return np.zeros(n)
    try:
        P = sla.solve_discrete_are(A.T, C.T, np.eye(n), np.eye(1))
        L = A @ P @ C.T @ np.linalg.inv(C @ P @ C.T + np.eye(1))
    except (np.linalg.LinAlgError, ValueError):
        return np.zeros(n)
    if np.max(np.abs(np.linalg.eigvals(A - L @ C))) >= 1.0:
        return np.zeros(n)
    return L[:, 0]


def _bumpless_basis(
    A: np.ndarray, B: np.ndarray, C: np.ndarray, D: float, horizon: int = 64
) -> tuple[np.ndarray, np.ndarray]:
    """(hold_u, hold_e) with x0 = u0 hold_u + e0 hold_e the bumpless initial state.

    x0 makes the first output exactly u0 and, with the error held at e0,
    minimises the tick-to-tick changes sum_k (u_{k+1} - u_k)^2 over `horizon`
    ticks: an integrating law then holds u0 exactly (zero cost), and one that
    cannot hold it relaxes along its slowest mode instead of jumping. Since
    u_{k+1} - u_k = C A^k ((A - I) x0 + B e0), x0 is linear in (u0, e0): both
    basis vectors are computed here, once.
    """
    n = A.shape[0]
    if n == 0:
        return np.zeros(0), np.zeros(0)
    cc = float(C[0] @ C[0])
    if cc == 0.0:
        return np.zeros(n), np.zeros(n)
    Od = np.empty((horizon, n))
    t = np.empty(horizon)
    row = C[0].copy()
    AmI = A - np.eye(n)
    for k in range(horizon):
        Od[k] = row @ AmI
        t[k] = -float(row @ B[:, 0])
        row = row @ A
    # x = xp + N y: xp meets u_0 = u0 exactly, the null space of C takes the rest.
    N = sla.null_space(C)
    out = []
    for xp, target in ((C[0] / cc, np.zeros(horizon)), (-D * C[0] / cc, t)):
        if N.shape[1]:
            y = np.linalg.lstsq(Od @ N, target - Od @ xp, rcond=1e-12)[0]
            xp = xp + N @ y
        out.append(xp)
    return out[0], out[1]


class StateSpaceLaw:
    """x[k+1] = A x + B e,  u = C x + D e  (float64), with limits and anti-windup.

    Anti-windup (observer form): when the output is limited, here or by the
    loop, the state is corrected by L (u_applied - u), i.e. the controller is
    run as an observer of the signal that really went to the plant, so an
    integrating or slow mode cannot wind up. With no limiting this is exactly
    the linear law.

    Bumpless start: `reset(u0)` defers to the first `step`, which sets the
    state so that the first output is exactly u0 for the error actually seen,
    and the next outputs (error held) change as little as the controller
    allows: an integrating law then holds u0 exactly; one without integral
    action can only relax towards K(1) e, and does so along its slowest mode.

    The state is a list of Python floats and the update loops over the
    non-zero entries of the (quasi-triangular) A: for the orders used here
    (<= 5) that is faster than numpy, whose per-call overhead (about a
    microsecond) dominates below order 9.
    """

    def __init__(
        self,
        name: str,
        ctrl: DiscreteController,
        limits: Limits = NO_LIMITS,
        *,
        anti_windup: bool = True,
    ) -> None:
        self.name = name
        self.ctrl = ctrl
        self.limits = limits
        self.anti_windup = anti_windup
        A, B, C, D = ctrl.A, ctrl.B[:, 0], ctrl.C[0, :], float(ctrl.D[0, 0])
        n = A.shape[0]
        self._n = n
        self._L = _aw_gain(A, ctrl.C) if anti_windup else np.zeros(n)
        # Bumpless start: x0 = u0 * hold_u + e0 * hold_e (see _bumpless_basis).
        self._hold_u, self._hold_e = _bumpless_basis(A, ctrl.B, ctrl.C, D)
        self._out = LawOutput(limits, ctrl.sample_time_s)
        # Python-float copies of everything the tick touches.
        # (floats for one law; arrays, one entry per rig, for the stacked law)
        self._rows: tuple[tuple[tuple[int, Any], ...], ...] = tuple(
            tuple((j, float(A[i, j])) for j in range(n) if A[i, j] != 0.0) for i in range(n)
        )
        self._b: list[Any] = [float(v) for v in B]
        self._c: list[Any] = [float(v) for v in C]
        self._d: Any = D
        self._l: list[Any] = [float(v) for v in self._L]
        self._hu: list[Any] = [float(v) for v in self._hold_u]
        self._he: list[Any] = [float(v) for v in self._hold_e]
        self._x: list[Any] = [0.0] * n
        self._xn: list[Any] = [0.0] * n

    @classmethod
    def stack(cls, laws: Sequence[StateSpaceLaw]) -> StateSpaceLaw:
        """N laws of one order as one law over arrays (the union of their A's non-zeros)."""
        first = laws[0]
        n_state = uniform(laws, "_n")
        new = object.__new__(cls)
        new.__dict__.update(first.__dict__)
        new._out = LawOutput.stack([law._out for law in laws])
        pattern = sorted({(i, j) for law in laws for i, row in enumerate(law._rows)
                          for j, _ in row})

        def per(get: Any) -> np.ndarray:
            return np.array([get(law) for law in laws], dtype=float)

        new._rows = tuple(
            tuple((j, per(lambda law, i=i, j=j: dict(law._rows[i]).get(j, 0.0)))
                  for i2, j in pattern if i2 == i) for i in range(n_state))
        new._b = [per(lambda law, i=i: law._b[i]) for i in range(n_state)]
        new._c = [per(lambda law, i=i: law._c[i]) for i in range(n_state)]
        new._d = per(lambda law: law._d)
        new._l = [per(lambda law, i=i: law._l[i]) for i in range(n_state)]
        new._hu = [per(lambda law, i=i: law._hu[i]) for i in range(n_state)]
        new._he = [per(lambda law, i=i: law._he[i]) for i in range(n_state)]
        new._x = [np.zeros(len(laws)) for _ in range(n_state)]
        new._xn = [np.zeros(len(laws)) for _ in range(n_state)]
        return new

    # -- lifecycle -------------------------------------------------------------------------
    def reset(self, u0_A: Any = 0.0) -> None:
        self._out.reset(u0_A)

    def _start(self, e: Any) -> None:
        u0 = self._out.start()
        x = self._x
        for i in range(self._n):
            x[i] = u0 * self._hu[i] + e * self._he[i]

    # -- tick ------------------------------------------------------------------------------
    def step(self, error_um: Any, measurement_um: Any) -> Any:
        e = error_um
        out = self._out
        if out.pending is not None:
            self._start(e)
        x = self._x
        xn = self._xn
        c = self._c
        u = self._d * e
        for j in range(self._n):
            u = u + c[j] * x[j]
        ul = out.limit(u)
        corr = ul - u
        b = self._b
        lg = self._l
        for i, row in enumerate(self._rows):
            acc = b[i] * e + lg[i] * corr
            for j, a in row:
                acc = acc + a * x[j]
            xn[i] = acc
        self._x, self._xn = xn, x
        return ul

    def applied(self, current_A: Any) -> None:
        corr = self._out.applied(current_A)
        if any_(corr != 0.0):  # (where it is 0 the state stays: x + l 0 = x)
            x = self._x
            lg = self._l
            for i in range(self._n):
                x[i] = x[i] + lg[i] * corr

    # -- introspection ---------------------------------------------------------------------
    def state(self) -> np.ndarray:
        return np.array(self._x)

    def describe(self) -> dict[str, Any]:
        num, den = self.ctrl.tf()
        return {
            "law": "state-space",
            "name": self.name,
            "sample_time_s": self.ctrl.sample_time_s,
            "method": self.ctrl.method,
            "order": self._n,
            "A": self.ctrl.A.tolist(),
            "B": self.ctrl.B.tolist(),
            "C": self.ctrl.C.tolist(),
            "D": self.ctrl.D.tolist(),
            "num": [float(v) for v in num],
            "den": [float(v) for v in den],
            "residualised_poles_rad_s": [
                [float(p.real), float(p.imag)] for p in self.ctrl.residualised_poles_rad_s
            ],
            "anti_windup_gain": [float(v) for v in self._L],
            "limits": self.limits.describe(),
        }


class PidLaw:
    """Parallel PID with derivative filter, limits and anti-windup; explicit dt.

    In "controller units" v = Kp e + I + D with the paper's positive gains, and
    u = PLANT_SIGN * v, so a positive error (deflection below reference) gives
    a heating (negative) current. Discretisation, per tick k:

        D_k = Tf/(Tf+dt) D_{k-1} + Kd/(Tf+dt) (s_k - s_{k-1})   (backward difference,
              s = e, or -y with derivative on measurement: no kick on setpoint steps)
        u_k = PLANT_SIGN (Kp e_k + I_k + D_k), then clamp and slew limit
        I_{k+1} = I_k + Ki dt e_k                               (forward Euler)

    i.e. C(z) = PLANT_SIGN [Kp + Ki dt/(z-1) + Kd (z-1)/((Tf+dt) z - Tf)].

    Anti-windup: "back-calculation" adds (dt/Tt) (u_limited - u) (in v units) to
    the integrator, also for limits the loop applies (reported via `applied`);
    "conditional" stops integrating while the output is limited and the error
    would push it further; "none" integrates regardless.
    """

    def __init__(
        self,
        name: str,
        kp: float,
        ki: float,
        kd: float,
        dt_s: float,
        *,
        derivative_filter_s: float,
        derivative_on_measurement: bool = False,
        anti_windup: str = "back-calculation",
        tracking_time_s: float | None = None,
        limits: Limits = NO_LIMITS,
    ) -> None:
        if dt_s <= 0:
            raise ValueError("dt_s must be positive")
        if anti_windup not in ("back-calculation", "conditional", "none"):
            raise ValueError(f"unknown anti-windup {anti_windup!r}")
        self.name = name
        self.kp, self.ki, self.kd = float(kp), float(ki), float(kd)
        self.dt = float(dt_s)
        self.tf = float(derivative_filter_s)
        self.on_measurement = derivative_on_measurement
        self.anti_windup = anti_windup
        self.limits = limits
        if tracking_time_s is None:
            if self.ki > 0 and self.kp > 0:
                ti = self.kp / self.ki
                tracking_time_s = math.sqrt(ti * self.kd / self.kp) if self.kd > 0 else ti
            else:
                tracking_time_s = 1.0
        self.tt = float(tracking_time_s)
        self._sign = PLANT_SIGN
        self._ad = self.tf / (self.tf + self.dt)
        self._bd = self.kd / (self.tf + self.dt)
        self._kidt = self.ki * self.dt
        self._kb = min(1.0, self.dt / self.tt)
        self._out = LawOutput(limits, dt_s)
        # (floats for one law; arrays, one entry per rig, for the stacked law)
        self._i: Any = 0.0
        self._d: Any = 0.0
        self._prev: Any = 0.0
        self._last_inc: Any = 0.0

    @classmethod
    def stack(cls, laws: Sequence[PidLaw]) -> PidLaw:
        """N PIDs of one anti-windup mode and derivative input as one over arrays."""
        new = object.__new__(cls)
        new.__dict__.update(laws[0].__dict__)
        for attr in ("anti_windup", "on_measurement", "_sign"):
            uniform(laws, attr)
        for attr in ("kp", "_ad", "_bd", "_kidt", "_kb"):
            setattr(new, attr, np.array([getattr(law, attr) for law in laws], dtype=float))
        new._out = LawOutput.stack([law._out for law in laws])
        n = len(laws)
        new._i, new._d, new._prev, new._last_inc = (np.zeros(n), np.zeros(n), np.zeros(n),
                                                    np.zeros(n))
        return new

    def reset(self, u0_A: Any = 0.0) -> None:
        self._out.reset(u0_A)

    def step(self, error_um: Any, measurement_um: Any) -> Any:
        e = error_um
        s_in = -measurement_um if self.on_measurement else e
        out = self._out
        if out.pending is not None:
            # Bumpless: integrator holds what the proportional part does not; no kick.
            self._i = self._sign * out.start() - self.kp * e
            self._d = 0.0
            self._prev = s_in
        self._d = self._ad * self._d + self._bd * (s_in - self._prev)
        self._prev = s_in
        v = self.kp * e + self._i + self._d
        u = self._sign * v
        ul = out.limit(u)
        inc = self._kidt * e
        if self.anti_windup == "back-calculation":
            inc = inc + self._kb * self._sign * (ul - u)
        elif self.anti_windup == "conditional":
            # limited, and integrating would push further into the limit: no integration
            inc = where((ul != u) & ((ul - u) * self._sign * inc < 0), 0.0, inc)
        self._i = self._i + inc
        self._last_inc = inc
        return ul

    def applied(self, current_A: Any) -> None:
        corr = self._out.applied(current_A)
        if any_(corr != 0.0):  # (where it is 0 nothing changes)
            if self.anti_windup == "back-calculation":
                self._i = self._i + self._kb * self._sign * corr
            elif self.anti_windup == "conditional":
                undo = corr * self._sign * self._last_inc < 0
                self._i = where(undo, self._i - self._last_inc, self._i)
                self._last_inc = where(undo, 0.0, self._last_inc)

    def discrete(self) -> DiscreteController:
        """The linear difference equations above as a DiscreteController (for analysis)."""
        s = self._sign
        # states at tick k: I_k and q_k = D_k - Kd/(Tf+dt) e_k (what D_k is before e_k)
        A = np.array([[1.0, 0.0], [0.0, self._ad]])
        B = np.array([[self._kidt], [self._bd * (self._ad - 1.0)]])
        C = s * np.array([[1.0, 1.0]])
        D = s * np.array([[self.kp + self._bd]])
        A, B, C, D = runtime_realisation(A, B, C, D)
        return DiscreteController.of(A, B, C, D, self.dt, "pid-euler")

    def describe(self) -> dict[str, Any]:
        num, den = self.discrete().tf()
        return {
            "law": "pid",
            "name": self.name,
            "sample_time_s": self.dt,
            "kp_A_per_um": self.kp,
            "ki_A_per_um_s": self.ki,
            "kd_A_s_per_um": self.kd,
            "plant_sign": self._sign,
            "derivative_filter_s": self.tf,
            "derivative_on_measurement": self.on_measurement,
            "anti_windup": self.anti_windup,
            "tracking_time_s": self.tt,
            "num": [float(v) for v in num],
            "den": [float(v) for v in den],
            "limits": self.limits.describe(),
        }
