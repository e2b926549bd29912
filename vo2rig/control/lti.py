"""Small SISO linear-system helpers: realisations, residualisation, discretisation.

Only numpy/scipy, so the daemon can build its laws without python-control.
Controllers are held as `StateSpace` (continuous) and `DiscreteController`
(the difference equations the loop runs, in A per um, sign as applied).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

METHODS = ("zoh", "tustin", "matched")


@dataclass(frozen=True)
class StateSpace:
    """A continuous SISO realisation x' = A x + B u, y = C x + D u (float64)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    @classmethod
    def of(cls, A: object, B: object, C: object, D: object) -> StateSpace:
        a = np.atleast_2d(np.asarray(A, dtype=float))
        n = 0 if a.size == 0 else a.shape[0]
        a = a.reshape(n, n)
        b = np.asarray(B, dtype=float).reshape(n, 1)
        c = np.asarray(C, dtype=float).reshape(1, n)
        d = np.asarray(D, dtype=float).reshape(1, 1)
        return cls(a, b, c, d)

    @property
    def order(self) -> int:
        return self.A.shape[0]

    def poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.A) if self.order else np.zeros(0, complex)

    def zpk(self) -> tuple[np.ndarray, np.ndarray, float]:
        """(zeros, poles, gain) with G = gain prod(s - z)/prod(s - p)."""
        return _zpk(self)

    def freqresp(self, s: np.ndarray | complex) -> np.ndarray:
        """G(s) at the (complex) points `s`."""
        pts = np.atleast_1d(np.asarray(s, dtype=complex))
        if self.order == 0:
            return np.full(pts.shape, self.D[0, 0], dtype=complex)
        eye = np.eye(self.order)
        out = np.empty(pts.shape, dtype=complex)
        for k, sk in enumerate(pts):
            out[k] = (self.C @ np.linalg.solve(sk * eye - self.A, self.B))[0, 0] + self.D[0, 0]
        return out

    def dc_gain(self) -> float:
        return float(self.freqresp(0.0)[0].real)

    def series(self, other: StateSpace) -> StateSpace:
        """`other` after `self` (the output of self drives other)."""
        n1, n2 = self.order, other.order
        A = np.block(
            [[self.A, np.zeros((n1, n2))], [other.B @ self.C, other.A]]
        ) if n1 + n2 else np.zeros((0, 0))
        B = np.vstack([self.B, other.B @ self.D])
        C = np.hstack([other.D @ self.C, other.C])
        D = other.D @ self.D
        return StateSpace.of(A, B, C, D)

    def scaled(self, k: float) -> StateSpace:
        return StateSpace.of(self.A, self.B, k * self.C, k * self.D)

    def to_control(self) -> object:
        """As a python-control system (imported lazily: design/analysis only)."""
        # here: python-control costs 2.7 s at start-up, only design and analysis need it
        import control

        return control.ss(self.A, self.B, self.C, self.D)


def _zpk(sys: StateSpace) -> tuple[np.ndarray, np.ndarray, float]:
    """Zeros as the finite generalised eigenvalues of the Rosenbrock pencil.

    Better conditioned than expanding polynomials (ss2tf) when the roots span
    many decades, as a near-optimal H-infinity controller's do.
    """
    n = sys.order
    p = np.linalg.eigvals(sys.A) if n else np.zeros(0, complex)
    if n == 0:
        return np.zeros(0, complex), p, float(sys.D[0, 0])
    M = np.block([[sys.A, sys.B], [sys.C, sys.D]])
    N = np.zeros((n + 1, n + 1))
    N[:n, :n] = np.eye(n)
    ev = sla.eigvals(M, N)
    z = ev[np.isfinite(ev) & (np.abs(ev) < 1e12)]
    # gain from one evaluation point away from every root
    scale = max(1.0, float(np.max(np.abs(np.concatenate([p, z]))))) if p.size else 1.0
    s0 = complex(0.0, 1.0) * (1.0 + 1e-3 * scale) + 0.37
    g = sys.freqresp(s0)[0]
    if g == 0:
        return z, p, 0.0
    k = g * np.prod(s0 - p) / np.prod(s0 - z)
    return z, p, float(k.real)


def _section(num: Sequence[float], den: Sequence[float]) -> StateSpace:
    """A proper first- or second-order section num(s)/den(s), den monic."""
    n = len(den) - 1
    numc = np.zeros(n + 1)
    numc[n + 1 - len(num):] = num
    d0 = numc[0]  # feedthrough
    rest = numc[1:] - d0 * np.asarray(den[1:])
    if n == 1:
        return StateSpace.of([[-den[1]]], [[1.0]], [[rest[0]]], d0)
    # controllable canonical form for a quadratic
    A = [[0.0, 1.0], [-den[2], -den[1]]]
    return StateSpace.of(A, [[0.0], [1.0]], [[rest[1], rest[0]]], d0)


def _group(roots: Sequence[complex]) -> tuple[list[float], list[tuple[float, float]]]:
    """Real roots and conjugate pairs (re, im>0); a pair is listed once."""
    tol = 1e-7
    reals: list[float] = []
    pairs: list[tuple[float, float]] = []
    for r in roots:
        r = complex(r)
        if abs(r.imag) <= tol * max(1.0, abs(r)):
            reals.append(r.real)
        elif r.imag > 0:
            pairs.append((r.real, r.imag))
    n_neg = sum(1 for r in roots if complex(r).imag < -tol * max(1.0, abs(complex(r))))
    if n_neg != len(pairs):
        raise ValueError("complex roots must come in conjugate pairs")
    return reals, pairs


def zpk_to_ss(zeros: Sequence[complex], poles: Sequence[complex], gain: float) -> StateSpace:
    """gain * prod(s - z) / prod(s - p) as a cascade of first/second-order sections.

    A cascade keeps coefficients of the size of the roots themselves, unlike a
    companion form of the expanded polynomials (Eq. (11) spans 1 to 4e4 rad/s).
    """
    zr, zp = _group(zeros)
    pr, pp = _group(poles)
    if len(zr) + 2 * len(zp) > len(pr) + 2 * len(pp):
        raise ValueError("improper: more zeros than poles")

    def quad(re: float, im: float) -> list[float]:
        return [1.0, -2.0 * re, re * re + im * im]

    # Each section: [denominator, numerator]; numerator degree <= denominator degree.
    pair_secs = [[quad(re, im), [1.0]] for re, im in pp]
    real_secs = [[[1.0, -p], [1.0]] for p in sorted(pr)]
    for re, im in zp:  # a complex zero pair needs a second-order section
        free = [s for s in pair_secs if len(s[1]) == 1]
        if free:
            free[0][1] = quad(re, im)
        else:  # merge two (zero-free) first-order sections into one
            first, second = [s for s in real_secs if len(s[1]) == 1][:2]
            real_secs.remove(first)
            real_secs.remove(second)
            pair_secs.append([np.polymul(first[0], second[0]).tolist(), quad(re, im)])
    secs = pair_secs + real_secs
    for z in sorted(zr):
        target = next(s for s in secs if len(s[1]) < len(s[0]))
        target[1] = np.polymul(target[1], [1.0, -z]).tolist()
    sys = StateSpace.of(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), gain)
    for den, num in secs:
        sys = sys.series(_section(num, den))
    return sys


def tf_to_ss(num: Sequence[float], den: Sequence[float]) -> StateSpace:
    import scipy.signal as sig  # heavy (about 1 s to import): only where needed

    A, B, C, D = sig.tf2ss(np.asarray(num, float), np.asarray(den, float))
    return StateSpace.of(A, B, C, D)


def residualise(sys: StateSpace, above_rad_s: float) -> tuple[StateSpace, np.ndarray]:
    """Remove the modes with |lambda| > above_rad_s, keeping their static effect.

    The state is split by an ordered real Schur form and a Sylvester
    decoupling; the fast states are set to their quasi-steady value
    (x_f = -A_f^-1 B_f u), which keeps the DC gain exactly and the response
    below `above_rad_s` closely. Returns the reduced system and the removed poles.
    """
    n = sys.order
    if n == 0:
        return sys, np.zeros(0, complex)
    lam = np.linalg.eigvals(sys.A)
    if np.all(np.abs(lam) <= above_rad_s):
        return sys, np.zeros(0, complex)
    T, Z, k = sla.schur(sys.A, output="real", sort=lambda re, im: math.hypot(re, im) <= above_rad_s)
    B = Z.T @ sys.B
    C = sys.C @ Z
    A1, A12, A2 = T[:k, :k], T[:k, k:], T[k:, k:]
    # Decouple: with x1 = x1' + X x2, the slow block no longer sees x2.
    X = sla.solve_sylvester(A1, -A2, -A12) if k else np.zeros((0, n - k))
    B1 = B[:k] - X @ B[k:]
    B2 = B[k:]
    C1 = C[:, :k]
    C2 = C[:, k:] + C1 @ X
    D = sys.D - C2 @ np.linalg.solve(A2, B2)
    removed = np.linalg.eigvals(A2)
    return StateSpace.of(A1, B1, C1, D), removed


@dataclass(frozen=True)
class DiscreteController:
    """x[k+1] = A x[k] + B e[k], u[k] = C x[k] + D e[k]; e in um, u in A (as applied)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    sample_time_s: float
    method: str
    residualised_poles_rad_s: tuple[complex, ...] = field(default=())

    @classmethod
    def of(
        cls,
        A: object,
        B: object,
        C: object,
        D: object,
        sample_time_s: float,
        method: str,
        residualised: Sequence[complex] = (),
    ) -> DiscreteController:
        s = StateSpace.of(A, B, C, D)
        return cls(s.A, s.B, s.C, s.D, float(sample_time_s), method, tuple(residualised))

    @property
    def order(self) -> int:
        return self.A.shape[0]

    def poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.A) if self.order else np.zeros(0, complex)

    def max_pole_abs(self) -> float:
        p = self.poles()
        return float(np.max(np.abs(p))) if p.size else 0.0

    def tf(self) -> tuple[np.ndarray, np.ndarray]:
        """(num, den) in descending powers of z, den monic."""
        if self.order == 0:
            return np.array([self.D[0, 0]]), np.array([1.0])
        # scipy.signal.ss2tf's formula for one input and output, without importing
        # scipy.signal (about a second of start-up): den = det(zI - A),
        # num = det(zI - A + B C) + (D - 1) den
        den = np.poly(self.A)
        num = np.poly(self.A - self.B @ self.C) + (self.D[0, 0] - 1.0) * den
        return np.atleast_1d(num), np.atleast_1d(den)

    def freqresp(self, w_rad_s: np.ndarray) -> np.ndarray:
        z = np.exp(1j * np.atleast_1d(w_rad_s) * self.sample_time_s)
        if self.order == 0:
            return np.full(z.shape, self.D[0, 0], dtype=complex)
        eye = np.eye(self.order)
        return np.array(
            [(self.C @ np.linalg.solve(zk * eye - self.A, self.B))[0, 0] + self.D[0, 0] for zk in z]
        )

    def dc_gain(self) -> float:
        """Gain at z = 1 (inf for an integrating controller)."""
        if self.order and np.min(np.abs(self.poles() - 1.0)) < 1e-12:
            return math.inf
        return float(self.freqresp(np.array([0.0]))[0].real)


def runtime_realisation(
    A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A well-scaled, quasi-triangular realisation of the same transfer function.

    Diagonal balancing evens out state magnitudes; the real Schur form makes A
    upper quasi-triangular, so a tick needs ~n^2/2 multiply-adds and the
    transformation (orthogonal) does not cost accuracy.
    """
    n = A.shape[0]
    if n == 0:
        return A, B, C, D
    _, (scale, _) = sla.matrix_balance(A, permute=False, separate=True)
    Ab = A / scale[:, None] * scale[None, :]
    Bb = B / scale[:, None]
    Cb = C * scale[None, :]
    T, Z = sla.schur(Ab, output="real")
    T[np.abs(T) < 1e-300] = 0.0
    return T, Z.T @ Bb, Cb @ Z, D.copy()


def _matched(sys: StateSpace, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Pole-zero matching z = exp(s dt); zeros at infinity go to z = -1 (as Tustin's).

    The gain matches at DC; with m integrators, it matches K(s) s^m at s = 0 to
    Kd(z) ((z - 1)/dt)^m at z = 1.
    """
    if sys.order == 0:
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), sys.D
    z, p, k = sys.zpk()
    if k == 0:
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.zeros((1, 1))
    tiny = 1e-9 * max(1.0, float(np.max(np.abs(p))))
    integ = np.abs(p) < tiny
    m = int(np.sum(integ))
    if np.any(np.abs(z) < tiny):
        raise ValueError("matched discretisation: the controller has a zero at s = 0")
    zd = np.concatenate([np.exp(z * dt), -np.ones(len(p) - len(z))])
    pd = np.exp(p * dt)
    pd[integ] = 1.0
    kc = k * np.prod(-z) / np.prod(-p[~integ])
    kd_unit = np.prod(1.0 - zd) / np.prod(1.0 - pd[~integ]) / dt**m
    kd = (kc / kd_unit).real
    ss = zpk_to_ss(list(zd), list(pd), kd)
    return ss.A, ss.B, ss.C, ss.D


def discretise(
    sys: StateSpace, dt_s: float, method: str, residualise_above_rad_s: float | None = None
) -> DiscreteController:
    """The difference equations for a continuous controller at period `dt_s`.

    Modes beyond `residualise_above_rad_s` (default: the Nyquist frequency
    pi/dt) are residualised first. A mode that fast cannot be represented by
    the sampled loop anyway, and each method mishandles it: Tustin maps
    s = -40830 rad/s (Eq. (11)) to z = -0.9992, a lightly damped pole at the
    Nyquist frequency that rings for thousands of ticks; ZOH/matched map it to
    z = exp(-5104) = 0, a wasted state carrying a one-tick-delayed copy of the
    mode's gain. Residualising keeps the DC gain exactly and changes the
    response below Nyquist only by the (small) phase those modes contributed
    there; Eq. (11) keeps -1 and -4.4 +- 1.6j and loses -89 and -40830 rad/s.
    """
    if method not in METHODS:
        raise ValueError(f"unknown discretisation method {method!r} (expected {METHODS})")
    wc = math.pi / dt_s if residualise_above_rad_s is None else residualise_above_rad_s
    slow, removed = residualise(sys, wc)
    if slow.order == 0:
        A, B, C, D = slow.A, slow.B, slow.C, slow.D
    elif method == "matched":
        A, B, C, D = _matched(slow, dt_s)
    else:
        import scipy.signal as sig  # heavy to import: only where needed

        A, B, C, D, _ = sig.cont2discrete(
            (slow.A, slow.B, slow.C, slow.D), dt_s, method="zoh" if method == "zoh" else "bilinear"
        )
    A, B, C, D = runtime_realisation(np.asarray(A), np.asarray(B), np.asarray(C), np.asarray(D))
    return DiscreteController.of(A, B, C, D, dt_s, method, list(removed))


def weight_zpk(
    gain: float, zeros_rad_s: Sequence[float], poles_rad_s: Sequence[float]
) -> StateSpace:
    """gain * prod(s/z + 1)/prod(s/p + 1) (corners in rad/s, roots at -z, -p)."""
    k = gain * float(np.prod(poles_rad_s)) / float(np.prod(zeros_rad_s))
    return zpk_to_ss([-z for z in zeros_rad_s], [-p for p in poles_rad_s], k)
