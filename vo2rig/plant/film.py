"""The VO2-coated cantilever: deflection and film resistance versus temperature.

Two Preisach operators carry the film's memory: the structural transition
(monoclinic -> rutile, which bends the cantilever) and the electronic one
(insulator -> metal, which drops the resistance). They are coupled but not
congruent, which is why deflection against resistance is nearly, not exactly,
free of hysteresis. The film is at the heater's temperature: heat transfer
through the cantilever is far faster than the Peltier stage (paper Sec. IV-A).
"""

from __future__ import annotations

import math
from functools import lru_cache

from vo2rig.plant.config import FilmConfig, PreisachComponent
from vo2rig.plant.preisach import EverettTable, PreisachOperator

_BOLTZMANN_EV_PER_K = 8.617333262e-5
_KELVIN = 273.15


@lru_cache(maxsize=8)
def _table(
    components: tuple[PreisachComponent, ...], lo: float, hi: float, step: float
) -> EverettTable:
    # Tables are pure functions of frozen config: share them between rigs.
    return EverettTable(components, lo, hi, step)


class VO2Film:
    def __init__(self, cfg: FilmConfig, temperature_C: float | None = None) -> None:
        self.cfg = cfg
        grid = (cfg.grid_min_C, cfg.grid_max_C, cfg.grid_step_C)
        self.structural = PreisachOperator(_table(cfg.structural, *grid))
        self.electronic = PreisachOperator(_table(cfg.electronic, *grid))
        self._ea_over_k = cfg.activation_eV / _BOLTZMANN_EV_PER_K
        self._ln_r_ins_20 = math.log(cfg.insulating_ohm_at_20C)
        self.temperature_C = cfg.reference_C
        self.reset(cfg.reference_C if temperature_C is None else temperature_C)

    @classmethod
    def from_config(cls, cfg: FilmConfig | None = None) -> VO2Film:
        return cls(cfg or FilmConfig())

    def reset(self, temperature_C: float) -> None:
        """Forget the history: the film was cold (fully monoclinic) and warmed to T."""
        self.structural.reset(temperature_C)
        self.electronic.reset(temperature_C)
        self.temperature_C = temperature_C

    def set_temperature(self, temperature_C: float) -> None:
        self.temperature_C = temperature_C
        self.structural.update(temperature_C)
        self.electronic.update(temperature_C)

    @property
    def structural_fraction(self) -> float:
        return self.structural.output()

    @property
    def deflection_um(self) -> float:
        cfg = self.cfg
        t = self.temperature_C
        phi = self.structural.output()
        precursor = self.structural.output(cfg.precursor_lead_C)
        monoclinic = cfg.insulating_slope_um_per_C * (t - cfg.reference_C)
        monoclinic -= cfg.precursor_dip_um * precursor
        rutile = cfg.transition_deflection_um + cfg.metallic_slope_um_per_C * (t - cfg.full_C)
        return (1.0 - phi) * monoclinic + phi * rutile

    @property
    def resistance_ohm(self) -> float:
        cfg = self.cfg
        t = self.temperature_C
        phi = self.electronic.output()
        inv_dt = 1.0 / (t + _KELVIN) - 1.0 / (cfg.reference_C + _KELVIN)
        ln_ins = self._ln_r_ins_20 + self._ea_over_k * inv_dt
        met = cfg.metallic_ohm_at_85C * (1.0 + cfg.metallic_tempco_per_C * (t - cfg.full_C))
        # Log-mixing of the two phases: the film's conduction is a network of both.
        return math.exp((1.0 - phi) * ln_ins + phi * math.log(met))
