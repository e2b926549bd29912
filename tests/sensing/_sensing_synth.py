"""Recordings for the self-sensing tests: a synthetic film and the simulated one.

The synthetic film is independent of `vo2rig.plant`: a few thousand relays in
temperature (Preisach, so minor loops have memory) for the structural
fraction; the electronic fraction uses the same relays with thresholds moved
earlier at the onset of the transition, so deflection against resistance
keeps a small residual hysteresis there (as in the paper, Sec. III).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from vo2rig.sensing.branches import Recording

DT_S = 0.125


def program(points: Sequence[float], rate_C_per_s: float = 0.1, dt_s: float = DT_S
            ) -> np.ndarray:
    """A piecewise-linear temperature program through `points`, sampled every dt_s."""
    temps = [float(points[0])]
    for a, b in zip(points[:-1], points[1:], strict=True):
        n = max(1, int(round(abs(b - a) / (rate_C_per_s * dt_s))))
        temps.extend(np.linspace(a, b, n + 1)[1:].tolist())
    return np.array(temps)


class SyntheticFilm:
    """Relay-Preisach film: deflection 0 -> 70 um and two decades of resistance drop.

    The structural and electronic transitions share most of their relays; a
    share `early_fraction` of the electronic weight switches earlier, with a
    wider loop (an independent set of relays), which leaves a residual loop of
    deflection against resistance of a few um, largest at the onset.
    """

    def __init__(self, seed: int = 3, relays: int = 3000, early_fraction: float = 0.08) -> None:
        rng = np.random.default_rng(seed)
        centre = rng.normal(66.0, 2.8, relays)
        half = np.clip(rng.normal(3.0, 0.7, relays), 0.3, None)
        self.alpha_s = centre + half
        self.beta_s = centre - half
        n_early = int(round(early_fraction * relays))
        c_e = rng.normal(61.0, 2.0, n_early)
        h_e = np.clip(rng.normal(4.5, 0.8, n_early), 0.3, None)
        keep = rng.permutation(relays)[: relays - n_early]
        self.alpha_e = np.concatenate((self.alpha_s[keep], c_e + h_e))
        self.beta_e = np.concatenate((self.beta_s[keep], c_e - h_e))

    @staticmethod
    def _run(temps: np.ndarray, alpha: np.ndarray, beta: np.ndarray) -> np.ndarray:
        state = np.zeros(len(alpha), dtype=bool)  # cold: every relay off
        out = np.empty(len(temps))
        for i, t in enumerate(temps):
            state |= t >= alpha
            state &= ~(t <= beta)
            out[i] = state.mean()
        return out

    def run(self, temps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """True (deflection_um, resistance_ohm) along a temperature history."""
        phi_s = self._run(temps, self.alpha_s, self.beta_s)
        phi_e = self._run(temps, self.alpha_e, self.beta_e)
        deflection = 70.0 * phi_s + 0.03 * (temps - 20.0) * (1.0 - phi_s)
        x_ins = 5.4 - 0.004 * (temps - 20.0)
        x_met = 3.2 + 0.0005 * (temps - 85.0)
        x = (1.0 - phi_e) * x_ins + phi_e * x_met
        return deflection, 10.0**x


def record(
    truth: tuple[np.ndarray, np.ndarray],
    temps: np.ndarray,
    *,
    seed: int = 0,
    deflection_noise_um: float = 0.1,
    resistance_noise: float = 1e-3,
    temperature_noise_C: float = 0.02,
    source: str = "test",
) -> Recording:
    """Add sensor noise to a true (deflection, resistance) history."""
    rng = np.random.default_rng(seed)
    d, r = truth
    n = len(temps)
    return Recording(
        t_s=np.arange(n) * DT_S,
        temperature_C=temps + temperature_noise_C * rng.standard_normal(n),
        resistance_ohm=r * (1.0 + resistance_noise * rng.standard_normal(n)),
        deflection_um=d + deflection_noise_um * rng.standard_normal(n),
        source=source,
    )


def film_truth(temps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The simulated rig's film (vo2rig.plant.film) driven through a temperature history."""
    from vo2rig.plant.film import VO2Film

    film = VO2Film.from_config()
    film.reset(float(temps[0]))
    d = np.empty(len(temps))
    r = np.empty(len(temps))
    for i, t in enumerate(temps.tolist()):
        film.set_temperature(t)
        d[i] = film.deflection_um
        r[i] = film.resistance_ohm
    return d, r


MAJOR = (20.0, 85.0, 20.0)
MINOR = (20.0, 70.0, 55.0, 75.0, 40.0, 85.0, 20.0)
MINOR_INNER = (20.0, 66.0, 60.0, 68.0, 62.0, 72.0, 50.0, 78.0, 64.0, 85.0, 20.0)
