"""Robust stability/performance analysis of a controller on the Fig. 4(b) interconnection.

For a controller K (error um -> current A, sign as applied):

* M = F_l(P, K), P the generalised plant with the time-constant uncertainty
  pulled out (`models.generalised_plant`); inputs [w_delta, d, n1, n2, y_ref],
  outputs [z_delta, e_w, u_w].
* Robust stability: ||M11||_inf (paper: 0.26). M11 is scalar, so this is also
  mu for the delta block alone.
* Nominal performance: ||M22||_inf, the weighted closed loop w -> z at delta = 0.
* Robust performance: an upper bound of mu over frequency for the structure
  {delta (1x1), full 4x2 performance block}: min over d > 0 of
  sigma_max(diag(d, I) M diag(1/d, I)). delta is real, but is treated as
  complex here, so the bound is conservative; for two blocks it equals complex
  mu (Doyle 1982). The paper reports 0.32 via D-K iteration.
* Robust performance for the real delta the paper has: for this structure mu
  can be computed exactly. Closing delta first, det(I - M Delta) = 0 iff
  (1 - M11 delta) det(I - F_u(M, delta) Delta_f) = 0, so mu = 1/k* with k* the
  smallest k for which k max_{|delta| <= k} sigma_max(F_u(M, delta)) >= 1
  (`mu_real_delta`; monotone in k, found by bisection, delta on a dense grid).
  The paper's 0.32 for Eq. (11) lies between this (0.275) and the complex bound.
* Loop margins of L = G K (continuous, with the Pade dead time) and of the
  sampled loop (exact 3-tick dead time, ZOH plant).
* Closed-loop poles of the discrete loop with the dead time, and the worst of
  every figure over a grid of delta in [-1, 1].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import control as ct
import numpy as np
from scipy.optimize import brentq, minimize_scalar

from vo2rig.control.config import ControlConfig, DesignModelConfig
from vo2rig.control.lti import DiscreteController, StateSpace
from vo2rig.control.models import discrete_plant, generalised_plant, plant_ss


@dataclass(frozen=True)
class Margins:
    gain_margin_db: float  # inf: the gain can grow without bound
    phase_margin_deg: float  # inf: |L| never crosses 1
    phase_crossover_rad_s: float
    gain_crossover_rad_s: float

    def as_dict(self, prefix: str = "") -> dict[str, float | None]:
        return {
            f"{prefix}gain_margin_db": _finite(self.gain_margin_db),
            f"{prefix}phase_margin_deg": _finite(self.phase_margin_deg),
            f"{prefix}phase_crossover_rad_s": _finite(self.phase_crossover_rad_s),
            f"{prefix}gain_crossover_rad_s": _finite(self.gain_crossover_rad_s),
        }


def _finite(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def loop_margins(L: Any, w: np.ndarray) -> Margins:
    """Gain/phase margins of a SISO loop L(jw) (callable on frequency in rad/s).

    Crossings are bracketed on the grid `w` and refined by root finding: the
    gain margin from the -180 degree crossings (Im L = 0, Re L < 0) with
    |L| < 1, the phase margin from the |L| = 1 crossings (smallest of each).
    """
    h = L(w)
    gm, wpc = math.inf, math.nan
    im = h.imag
    for k in np.nonzero(np.sign(im[:-1]) != np.sign(im[1:]))[0]:
        if h[k].real >= 0 and h[k + 1].real >= 0:
            continue
        lw = brentq(lambda lw: L(np.array([math.exp(lw)]))[0].imag,
                    math.log(w[k]), math.log(w[k + 1]))
        hc = L(np.array([math.exp(lw)]))[0]
        if hc.real < 0 and abs(hc) < 1 and 1 / abs(hc) < gm:
            gm, wpc = 1 / abs(hc), math.exp(lw)
    pm, wgc = math.inf, math.nan
    lm = np.log(np.abs(h))
    for k in np.nonzero(np.sign(lm[:-1]) != np.sign(lm[1:]))[0]:
        lw = brentq(lambda lw: math.log(abs(L(np.array([math.exp(lw)]))[0])),
                    math.log(w[k]), math.log(w[k + 1]))
        hc = L(np.array([math.exp(lw)]))[0]
        p = (math.degrees(np.angle(hc)) + 180.0 + 180.0) % 360.0 - 180.0
        if p < pm:
            pm, wgc = p, math.exp(lw)
    return Margins(20 * math.log10(gm) if math.isfinite(gm) else math.inf, pm, wpc, wgc)


def mu_upper_bound(M: np.ndarray) -> tuple[float, float]:
    """(bound, d): min over d of sigma_max(diag(d, I) M diag(1/d, I)); block 0 is scalar.

    sigma_max(D M D^-1) is convex in log d, so a coarse scan brackets the
    minimum and a bounded scalar search polishes it.
    """
    r = np.linalg.norm(M[0, 1:])
    c = np.linalg.norm(M[1:, 0])
    rest = max(abs(M[0, 0]), np.linalg.svd(M[1:, 1:], compute_uv=False)[0])
    if r < 1e-14 or c < 1e-14:
        return float(rest), 1.0
    ld0 = 0.5 * math.log(c / r)
    grid = ld0 + np.linspace(-8.0, 8.0, 33)
    stack = np.repeat(M[None, :, :], grid.size, axis=0)
    d = np.exp(grid)
    stack[:, 0, 1:] *= d[:, None]
    stack[:, 1:, 0] /= d[:, None]
    vals = np.linalg.svd(stack, compute_uv=False)[:, 0]
    k = int(np.argmin(vals))

    def f(ld: float) -> float:
        Md = M.copy()
        Md[0, 1:] *= math.exp(ld)
        Md[1:, 0] /= math.exp(ld)
        return float(np.linalg.svd(Md, compute_uv=False)[0])

    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    res = minimize_scalar(f, bounds=(lo, hi), method="bounded", options={"xatol": 1e-7})
    best = min(float(res.fun), float(vals[k]))
    return best, math.exp(float(res.x) if res.fun <= vals[k] else grid[k])


def _sigma_max(F: np.ndarray) -> np.ndarray:
    """Largest singular value of each matrix in a stack (closed form for two rows)."""
    if F.shape[1] != 2:
        return np.linalg.svd(F, compute_uv=False)[:, 0]
    a = np.sum(np.abs(F[:, 0]) ** 2, axis=1)
    c = np.sum(np.abs(F[:, 1]) ** 2, axis=1)
    b = np.sum(F[:, 0] * F[:, 1].conj(), axis=1)
    lam = 0.5 * (a + c) + np.sqrt(0.25 * (a - c) ** 2 + np.abs(b) ** 2)
    return np.sqrt(lam)


def mu_real_delta(M: np.ndarray, grid: int = 161) -> float:
    """mu of M for {real scalar delta in [-1, 1] scaled, full complex block}, exactly.

    See the module docstring; delta enters only through F_u(M, delta), evaluated on
    `grid` points of [-k, k] (ends included, where the maximum usually sits).
    """
    scale = float(np.max(np.abs(M)))
    if scale == 0.0:
        return 0.0
    M = M / scale  # mu is homogeneous: mu(c M) = |c| mu(M)
    m11 = M[0, 0]
    m2112 = M[1:, :1] @ M[:1, 1:]
    m22 = M[1:, 1:]
    unit = np.linspace(-1.0, 1.0, grid)

    def f(k: float) -> float:
        d = k * unit
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            F = m22[None] + (d / (1.0 - m11 * d))[:, None, None] * m2112[None]
            s = _sigma_max(F)
        return k * float(np.max(np.where(np.isfinite(s), s, np.inf)))

    lo = 0.0
    hi = 1.0 / max(mu_upper_bound(M)[0], 1e-12)  # real mu <= complex bound: f(hi) >= 1
    if f(hi) < 1.0:  # gridding missed the maximiser; widen until it is found
        while f(hi) < 1.0 and hi < 1e9:
            hi *= 2.0
        if hi >= 1e9:
            return 0.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if f(mid) >= 1.0:
            hi = mid
        else:
            lo = mid
        if hi - lo <= 1e-8 * hi:
            break
    return scale / hi


def _freqresp(sys: Any, w: np.ndarray) -> np.ndarray:
    """(p, m, nw) complex frequency response of a python-control system."""
    resp = sys(1j * w) if sys.isctime() else sys(np.exp(1j * w * sys.dt))
    return np.asarray(resp, dtype=complex).reshape(sys.noutputs, sys.ninputs, w.size)


def discrete_closed_loop(
    Kd: DiscreteController, model: DesignModelConfig, delta: float = 0.0
) -> np.ndarray:
    """A of the sampled loop (e = -y, ZOH plant with exact dead time, controller Kd)."""
    Ap, Bp, Cp = discrete_plant(model, Kd.sample_time_s, delta)
    Ak, Bk, Ck, Dk = Kd.A, Kd.B, Kd.C, Kd.D
    return np.block([[Ap - Bp @ Dk @ Cp, Bp @ Ck], [-Bk @ Cp, Ak]])


def discrete_loop(Kd: DiscreteController, model: DesignModelConfig, delta: float = 0.0) -> Any:
    """L(z) = G(z) Kd(z) as a python-control discrete system."""
    Ap, Bp, Cp = discrete_plant(model, Kd.sample_time_s, delta)
    dt = Kd.sample_time_s
    G = ct.ss(Ap, Bp, Cp, np.zeros((1, 1)), dt)
    return G * ct.ss(Kd.A, Kd.B, Kd.C, Kd.D, dt) if Kd.order else G * float(Kd.D[0, 0])


@dataclass
class Analysis:
    """Every figure of one controller; `summary()` is the JSON part."""

    m11_hinf: float
    m11_peak_rad_s: float
    nominal_performance: float
    nominal_performance_peak_rad_s: float
    mu_peak: float
    mu_peak_rad_s: float
    mu_real_peak: float
    mu_real_peak_rad_s: float
    margins: Margins
    discrete_margins: Margins
    closed_loop_max_pole_abs: float
    worst: dict[str, Any]
    per_delta: list[dict[str, Any]]
    steady_state: dict[str, Any]
    stable: bool
    # frequency data for plots
    w: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    m11_w: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    m22_w: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    mu_w: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))

    def summary(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "m11_hinf": _finite(self.m11_hinf),
            "m11_peak_rad_s": _finite(self.m11_peak_rad_s),
            "mu_peak": _finite(self.mu_peak),
            "mu_peak_rad_s": _finite(self.mu_peak_rad_s),
            "mu_peak_real_delta": _finite(self.mu_real_peak),
            "mu_peak_real_delta_rad_s": _finite(self.mu_real_peak_rad_s),
            "nominal_performance": _finite(self.nominal_performance),
            "nominal_performance_peak_rad_s": _finite(self.nominal_performance_peak_rad_s),
            **self.margins.as_dict(),
            "closed_loop_max_pole_abs": self.closed_loop_max_pole_abs,
            "closed_loop_max_pole_abs_worst_delta": self.worst["closed_loop_max_pole_abs"],
            "worst_delta": self.worst,
            "per_delta": self.per_delta,
            "steady_state": self.steady_state,
            "continuous_closed_loop_stable": self.stable,
        }
        return out


def _peak(fn: Any, w: np.ndarray, vals: np.ndarray) -> tuple[float, float]:
    """Refine a grid maximum of fn(w) between the neighbouring grid points."""
    k = int(np.argmax(vals))
    lo, hi = math.log(w[max(k - 1, 0)]), math.log(w[min(k + 1, w.size - 1)])
    res = minimize_scalar(lambda lw: -fn(math.exp(lw)), bounds=(lo, hi), method="bounded",
                          options={"xatol": 1e-6})
    if -res.fun > vals[k]:
        return float(-res.fun), float(math.exp(res.x))
    return float(vals[k]), float(w[k])


def analyse(cfg: ControlConfig, K: StateSpace, Kd: DiscreteController) -> Analysis:
    """All robustness figures of a continuous controller K and its discrete form Kd."""
    a = cfg.analysis
    w = np.logspace(math.log10(a.freq_min_rad_s), math.log10(a.freq_max_rad_s), a.freq_points)
    Kct = K.to_control()
    P = generalised_plant(cfg)
    M = P.lft(Kct)
    stable = bool(np.all(np.real(M.poles()) < 0))
    H = _freqresp(M, w)
    m11_w = np.abs(H[0, 0, :])
    m22_w = np.array([np.linalg.svd(H[1:, 1:, k], compute_uv=False)[0] for k in range(w.size)])
    mu_w = np.array([mu_upper_bound(H[:, :, k])[0] for k in range(w.size)])

    def at(wk: float) -> np.ndarray:
        return _freqresp(M, np.array([wk]))[:, :, 0]

    if stable:
        m11, w11 = _peak(lambda x: abs(at(x)[0, 0]), w, m11_w)
        m22, w22 = _peak(lambda x: np.linalg.svd(at(x)[1:, 1:], compute_uv=False)[0], w, m22_w)
        mu, wmu = _peak(lambda x: mu_upper_bound(at(x))[0], w, mu_w)
        # exact real-delta mu where the complex bound says it can matter
        sel = np.nonzero(mu_w >= 0.5 * mu)[0][::2]
        mur_w = np.array([mu_real_delta(H[:, :, k]) for k in sel])
        mur, wmur = _peak(lambda x: mu_real_delta(at(x)), w[sel], mur_w)
    else:
        m11 = m22 = mu = mur = math.inf
        w11 = w22 = wmu = wmur = math.nan

    nyq = math.pi / Kd.sample_time_s
    wd = w[w < nyq * (1 - 1e-9)]

    def cont_loop(delta: float) -> Any:
        G = plant_ss(cfg.model, delta)
        return lambda x: G.freqresp(1j * x) * K.freqresp(1j * x)

    def disc_loop(delta: float) -> Any:
        Ld = discrete_loop(Kd, cfg.model, delta)
        return lambda x: _freqresp(Ld, np.atleast_1d(x))[0, 0, :]

    margins = loop_margins(cont_loop(0.0), w)
    dmargins = loop_margins(disc_loop(0.0), wd)
    cl0 = float(np.max(np.abs(np.linalg.eigvals(discrete_closed_loop(Kd, cfg.model, 0.0)))))

    per_delta = []
    for delta in np.linspace(-1.0, 1.0, a.delta_grid_points):
        Pd = generalised_plant(cfg, delta=float(delta), uncertainty=False)
        Md = Pd.lft(Kct)
        perf = float(ct.norm(Md, "inf")) if np.all(np.real(Md.poles()) < 0) else math.inf
        mg = loop_margins(cont_loop(float(delta)), w)
        dmg = loop_margins(disc_loop(float(delta)), wd)
        clp = float(np.max(np.abs(np.linalg.eigvals(
            discrete_closed_loop(Kd, cfg.model, float(delta))))))
        per_delta.append({
            "delta": float(delta),
            "performance": _finite(perf),
            "gain_margin_db": _finite(mg.gain_margin_db),
            "phase_margin_deg": _finite(mg.phase_margin_deg),
            "discrete_gain_margin_db": _finite(dmg.gain_margin_db),
            "discrete_phase_margin_deg": _finite(dmg.phase_margin_deg),
            "closed_loop_max_pole_abs": clp,
        })

    def worst(key: str, fn: Any) -> tuple[float | None, float]:
        vals = [(r[key] if r[key] is not None else (math.inf if fn is max else -math.inf),
                 r["delta"]) for r in per_delta]
        v, dl = fn(vals, key=lambda t: t[0])
        return _finite(v), dl

    worst_d: dict[str, Any] = {}
    for key, fn in (("performance", max), ("gain_margin_db", min), ("phase_margin_deg", min),
                    ("discrete_gain_margin_db", min), ("discrete_phase_margin_deg", min),
                    ("closed_loop_max_pole_abs", max)):
        v, dl = worst(key, fn)
        worst_d[key] = v
        worst_d[f"{key}_at_delta"] = dl

    return Analysis(
        m11, w11, m22, w22, mu, wmu, mur, wmur, margins, dmargins, cl0, worst_d, per_delta,
        steady_state(cfg, K, Kd), stable, w, m11_w, m22_w, mu_w,
    )


def steady_state(cfg: ControlConfig, K: StateSpace, Kd: DiscreteController) -> dict[str, Any]:
    """DC behaviour on the nominal linear plant, and what holding a current costs.

    Without feedforward, a steady current I needs a standing error I / K(1); the
    `hold_*` figures use `analysis.hold_current_A` (Table I: about -0.7 A holds
    35 um).
    """
    g_plant = plant_ss(cfg.model, 0.0, pade=False).dc_gain()  # um/A, negative
    kd1 = Kd.dc_gain()
    integrating = math.isinf(kd1)
    err_frac = 0.0 if integrating else 1.0 / (1.0 + g_plant * kd1)
    hold = cfg.analysis.hold_current_A
    return {
        "dc_gain_A_per_um": None if integrating else kd1,
        "integrating": integrating,
        "plant_dc_gain_um_per_A": g_plant,
        "error_fraction_of_reference_step": err_frac,
        "hold_current_A": hold,
        "hold_error_um_without_feedforward": 0.0 if integrating else hold / kd1,
        "hold_error_um_per_10mA_feedforward_error": 0.0 if integrating else 0.01 / abs(kd1),
    }
