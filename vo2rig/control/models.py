"""The design model of Fig. 4(b): plant, weights, and the generalised plant with delta.

Signals (units): current I in A, temperature T in C (an increment about the
operating point), deflection y in um. The plant is

    A(s) = Pade1(td) * PLANT_SIGN * A0 / (tau s + 1),   tau = tau0 (1 + rho delta)
    y      = Kc T + Wn1 n1           (actual deflection, Eq. (2))
    y_self = y + Wn2 n2              (self-sensed deflection, Eq. (3))
    I      = I_c + Wd d              (current disturbance at the plant input)

with performance outputs z = [We (y_ref - y), Wu I_c] and the controller
measuring e = y_ref - y_self. The time-constant uncertainty is pulled out as
an exact LFT: from tau T' = -T + PLANT_SIGN A0 p,

    T' = h - rho w,  z_delta = h - rho w,  w = delta z_delta,  h = (-T + PLANT_SIGN A0 p)/tau0,

so closing w = delta z_delta gives T' = h / (1 + rho delta) for every delta.
For the closed loop this makes M11 = -(rho tau0 s / (tau0 s + 1)) S(s), with S the
sensitivity; the tests check the realisation against that expression.

python-control is used here (design/analysis only, never in the loop).
"""

from __future__ import annotations

import math

import control as ct
import numpy as np

from vo2rig.control.config import ControlConfig, DesignModelConfig, WeightConfig, WeightsConfig
from vo2rig.control.conventions import PLANT_SIGN
from vo2rig.control.lti import StateSpace, weight_zpk

P_INPUTS = ("w_delta", "d", "n1", "n2", "y_ref", "i_c")
P_OUTPUTS = ("z_delta", "e_w", "u_w", "e_meas")


def weight_ss(w: WeightConfig) -> StateSpace:
    return weight_zpk(w.gain, w.zeros_rad_s, w.poles_rad_s)


def _named(sys: StateSpace, name: str, inp: str, out: str) -> ct.StateSpace:
    return ct.ss(sys.A, sys.B, sys.C, sys.D, inputs=inp, outputs=out, name=name)


def pade1(dead_time_s: float) -> StateSpace:
    """First-order Pade approximation (1 - td s/2)/(1 + td s/2) of a dead time."""
    if dead_time_s == 0:
        return StateSpace.of(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), 1.0)
    a = 2.0 / dead_time_s
    return StateSpace.of([[-a]], [[1.0]], [[2.0 * a]], -1.0)


def thermal_block(model: DesignModelConfig, delta: float = 0.0) -> ct.StateSpace:
    """Inputs [w_delta, p], outputs [z_delta, T]; tau = tau_s (1 + rho delta) with w = 0."""
    tau = model.tau_s * (1.0 + model.tau_uncertainty * delta)
    rho = model.tau_uncertainty
    k = PLANT_SIGN * model.gain_C_per_A
    A = [[-1.0 / tau]]
    B = [[-rho, k / tau]]
    C = [[-1.0 / tau], [1.0]]
    D = [[-rho, k / tau], [0.0, 0.0]]
    return ct.ss(A, B, C, D, inputs=["w_delta", "p"], outputs=["z_delta", "T"], name="thermal")


def generalised_plant(
    cfg: ControlConfig,
    weights: WeightsConfig | None = None,
    *,
    delta: float = 0.0,
    uncertainty: bool = True,
) -> ct.StateSpace:
    """P(s) of Fig. 5(a): inputs P_INPUTS, outputs P_OUTPUTS (w_delta/z_delta if `uncertainty`).

    `delta` perturbs the time constant directly (for worst-case sweeps); with
    `uncertainty=False` the delta channel is dropped, giving F_u(P, 0) at that delta.
    """
    m = cfg.model
    w = cfg.weights if weights is None else weights
    blocks = [
        _named(weight_ss(w.wd), "Wd", "d", "d_w"),
        _named(weight_ss(w.wn1), "Wn1", "n1", "n1_w"),
        _named(weight_ss(w.wn2), "Wn2", "n2", "n2_w"),
        _named(weight_ss(w.we), "We", "e_y", "e_w"),
        _named(weight_ss(w.wu), "Wu", "i_c", "u_w"),
        _named(pade1(m.dead_time_s), "pade", "i", "p"),
        thermal_block(m, delta),
        ct.summing_junction(["i_c", "d_w"], "i", name="sum_i"),
        ct.ss([], [], [], [[m.kc_um_per_C]], inputs="T", outputs="y_T", name="Kc"),
        ct.summing_junction(["y_T", "n1_w"], "y", name="sum_y"),
        ct.summing_junction(["y", "n2_w"], "y_self", name="sum_self"),
        ct.summing_junction(["y_ref", "-y"], "e_y", name="sum_e"),
        ct.summing_junction(["y_ref", "-y_self"], "e_meas", name="sum_meas"),
    ]
    inputs = list(P_INPUTS if uncertainty else P_INPUTS[1:])
    outputs = list(P_OUTPUTS if uncertainty else P_OUTPUTS[1:])
    P = ct.interconnect(
        blocks, inplist=inputs, outlist=outputs, inputs=inputs, outputs=outputs, name="P",
        check_unused=False,
    )
    return ct.ss(P.A, P.B, P.C, P.D, inputs=inputs, outputs=outputs, name="P")


def plant_ss(model: DesignModelConfig, delta: float = 0.0, pade: bool = True) -> StateSpace:
    """Current (A) -> deflection (um), Kc * A(s): the loop the controller sees, noise-free."""
    tau = model.tau_s * (1.0 + model.tau_uncertainty * delta)
    k = PLANT_SIGN * model.gain_C_per_A * model.kc_um_per_C
    therm = StateSpace.of([[-1.0 / tau]], [[1.0]], [[k / tau]], 0.0)
    return pade1(model.dead_time_s).series(therm) if pade else therm


def discrete_plant(
    model: DesignModelConfig, dt_s: float, delta: float = 0.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact ZOH sampling of Kc * A0/(tau s + 1) with the dead time as whole/fractional ticks.

    Returns (A, B, C) of x[k+1] = A x + B u, y = C x, states [T, u[k-1], ..., u[k-N]].
    For the paper (0.375 s = 3 ticks) this is b z^-3 / (z - a).
    """
    tau = model.tau_s * (1.0 + model.tau_uncertainty * delta)
    k = PLANT_SIGN * model.gain_C_per_A
    ticks = model.dead_time_s / dt_s
    n = int(math.floor(ticks + 1e-9))
    theta = max(0.0, (ticks - n) * dt_s)
    a = math.exp(-dt_s / tau)
    b1 = k * (1.0 - math.exp(-(dt_s - theta) / tau))
    b2 = k * (math.exp(-(dt_s - theta) / tau) - a)
    nreg = n + (1 if theta > 1e-12 else 0)
    A = np.zeros((1 + nreg, 1 + nreg))
    B = np.zeros((1 + nreg, 1))
    A[0, 0] = a
    if nreg:
        B[1, 0] = 1.0
        for i in range(2, 1 + nreg):
            A[i, i - 1] = 1.0
    # T[k+1] gets b1 u[k-n] (+ b2 u[k-n-1]); register slot i holds u[k-i]
    if n == 0:
        B[0, 0] += b1
    else:
        A[0, n] += b1
    if theta > 1e-12:
        A[0, n + 1] += b2
    C = np.zeros((1, 1 + nreg))
    C[0, 0] = model.kc_um_per_C
    return A, B, C
