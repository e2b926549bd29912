"""Plant families: distributions over the simulated rig's physical parameters.

A family is a YAML file (`config/families/NAME.yaml`)::

    description: ...
    base: ../rig.yaml              # the rig config the draws start from (relative to the file)
    seed_sets: {design: 16001, held-out: 16002}
    parameters:                    # any of PARAMETERS; one not given is fixed at the base's value
      tau_heating_s: {type: uniform, low: 18.0, high: 35.0}
      heating_gain_C_per_A: {type: normal, mean: 50.55, sd: 3.8, low: 43.0, high: 58.1}
      insulating_ohm_at_20C: {type: log-uniform, low: 1.0e5, high: 6.0e5}
      ambient_C: {type: fixed, value: 25.0}

Distributions: `fixed` (value), `uniform` (low, high), `normal` (mean, sd, truncated to
[low, high], which are required), `log-uniform` (0 < low < high). Every bound lies inside the
parameter's physical range (`Parameter.low/high`), checked at load with one message naming the
file and key. A parameter with a `quantum_*` (the dead time: whole internal steps of the
plant's delay line) is rounded to it after drawing.

A draw is a pure function of (family, seed, index): parameter `name` of draw `index` under
`seed` is the inverse CDF of one uniform number from
`numpy.random.default_rng([seed, index, crc32(name)])`, so it depends on nothing else (not the
worker count, not the order of drawing, not the other parameters' distributions).

Named seed sets: `design` for tuning controllers, `held-out` for reporting only; a tuning
caller passes `purpose="tuning"` to `draws` (or `seed_for`), which refuses `held-out`.

API (for campaigns and tuning code)::

    fam = load_family(path)                        # or find_family(name, config_dir)
    for draw in fam.draws("design", n=20):         # Draw(family, seed_set, seed, index, values)
        rig = fam.apply(draw)                      # a validated RigConfig for that rig
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import zlib
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from statistics import NormalDist
from typing import Any, ClassVar

from vo2rig.config.builtin import defaults_dir, find_in, search_path, tried
from vo2rig.config.files import read_yaml
from vo2rig.config.rig import LoadedConfig, RigConfig, find_config, load_config
from vo2rig.config.schema import SEED_MAX, ConfigError, build, num, to_plain
from vo2rig.plant.config import FILM_MODELS, PlantConfig

SEED_SETS = ("design", "held-out")
MAX_DRAWS = 1_000_000


# -- distributions ----------------------------------------------------------------------------

@dataclass(frozen=True)
class Fixed:
    TYPE_TAG: ClassVar[str] = "fixed"
    value: float = num(ge=-1e12, le=1e12)

    def bounds(self) -> tuple[float, float]:
        return self.value, self.value

    def ppf(self, u: float) -> float:
        return self.value


class _Range:
    """A distribution on [low, high], low < high."""

    low: float
    high: float

    def __post_init__(self) -> None:
        if not self.high > self.low:
            raise ValueError(f"high: expected more than low = {self.low:g}, got {self.high:g}")

    def bounds(self) -> tuple[float, float]:
        return self.low, self.high


@dataclass(frozen=True)
class Uniform(_Range):
    TYPE_TAG: ClassVar[str] = "uniform"
    low: float = num(ge=-1e12, le=1e12)
    high: float = num(ge=-1e12, le=1e12)

    def ppf(self, u: float) -> float:
        return self.low + u * (self.high - self.low)


@dataclass(frozen=True)
class LogUniform(_Range):
    TYPE_TAG: ClassVar[str] = "log-uniform"
    low: float = num(gt=0, le=1e12)
    high: float = num(gt=0, le=1e12)

    def ppf(self, u: float) -> float:
        a, b = math.log(self.low), math.log(self.high)
        return min(self.high, max(self.low, math.exp(a + u * (b - a))))


@dataclass(frozen=True)
class TruncatedNormal(_Range):
    TYPE_TAG: ClassVar[str] = "normal"
    mean: float = num(ge=-1e12, le=1e12)
    sd: float = num(gt=0, le=1e12)
    low: float = num(ge=-1e12, le=1e12)  # the truncation: required, the physical range
    high: float = num(ge=-1e12, le=1e12)

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.low <= self.mean <= self.high:
            raise ValueError(f"mean: expected within low .. high = {self.low:g} .. "
                             f"{self.high:g}, got {self.mean:g}")

    def ppf(self, u: float) -> float:
        std = NormalDist()
        pa = std.cdf((self.low - self.mean) / self.sd)
        pb = std.cdf((self.high - self.mean) / self.sd)
        p = min(max(pa + u * (pb - pa), 1e-300), 1.0 - 1e-16)  # inv_cdf wants 0 < p < 1
        x = self.mean + self.sd * std.inv_cdf(p)
        return min(self.high, max(self.low, x))


@dataclass(frozen=True)
class Choice:
    """One of several named options (the film's structure), drawn with the given weights.

    Its value in a draw is the option's index in `CHOICES` of the parameter (a number, like
    every draw value); `Draw.as_dict` also gives the name."""

    TYPE_TAG: ClassVar[str] = "choice"
    values: tuple[str, ...] = field(metadata={"min_items": 1, "max_items": 16})
    weights: tuple[float, ...] | None = num(None, gt=0, le=1e6)

    def __post_init__(self) -> None:
        if len(set(self.values)) != len(self.values):
            raise ValueError("values: expected each option once")
        if self.weights is not None and len(self.weights) != len(self.values):
            raise ValueError(f"weights: expected {len(self.values)} (one per value), got "
                             f"{len(self.weights)}")

    def codes(self, options: tuple[str, ...]) -> list[float]:
        unknown = [v for v in self.values if v not in options]
        if unknown:
            raise ValueError(f"values: unknown option {unknown[0]!r} (expected "
                             f"{', '.join(options)})")
        return [float(options.index(v)) for v in self.values]

    def bounds(self) -> tuple[float, float]:
        return 0.0, float(len(self.values) - 1)  # checked against the options by load_family

    def ppf(self, u: float) -> float:
        """The chosen option's place in `values` (load_family maps it to the option's code)."""
        w = self.weights or (1.0,) * len(self.values)
        total = sum(w)
        acc = 0.0
        for i, wi in enumerate(w):
            acc += wi / total
            if u < acc:
                return float(i)
        return float(len(w) - 1)


Distribution = Fixed | Uniform | LogUniform | TruncatedNormal | Choice


# -- the parameters of the simulated rig --------------------------------------------------------

Plain = dict[str, Any]  # the plant section as plain data (to_plain)


@dataclass(frozen=True)
class Parameter:
    """One physical parameter: its physical range, how to read it from and write it to a rig."""

    name: str
    low: float
    high: float
    doc: str
    get: Callable[[Plain], float]
    set: Callable[[Plain, float, Plain], None]  # (plant, value, base plant)
    quantum: Callable[[Plain], float] | None = None  # rounding step, from the plant
    choices: tuple[str, ...] | None = None  # a named option: the value is its index here


def _path(*keys: str | int) -> tuple[Callable[[Plain], float], Callable[[Plain, float, Plain],
                                                                       None]]:
    def get(p: Plain) -> float:
        node: Any = p
        for k in keys:
            node = node[k]
        return float(node)

    def put(p: Plain, v: float, base: Plain) -> None:
        node: Any = p
        for k in keys[:-1]:
            node = node[k]
        node[keys[-1]] = v

    return get, put


def _tau(p: Plain, which: str) -> float:
    th = p["thermal"]
    return float(th["tau_s"] * (1.0 + th["tau_uncertainty"] * th[f"delta_{which}"]))


def _set_tau(which: str) -> Callable[[Plain, float, Plain], None]:
    other = "cooling" if which == "heating" else "heating"

    def put(p: Plain, v: float, base: Plain) -> None:
        th = p["thermal"]
        mine, theirs = v, _tau(p, other)
        if mine == _tau(p, which):
            return
        mean = 0.5 * (mine + theirs)
        u = th["tau_uncertainty"]
        if abs(mine - theirs) / (mine + theirs) > u:
            u = 0.99  # wide enough for any two positive time constants within 1:199
        th.update(tau_s=mean, tau_uncertainty=u, **{f"delta_{which}": (mine / mean - 1.0) / u,
                                                     f"delta_{other}": (theirs / mean - 1.0) / u})

    return put


def _components(p: Plain) -> tuple[list[Plain], list[Plain]]:
    film = p["film"]
    return film["structural"], film["electronic"]


def _centre(p: Plain) -> float:
    return float(_components(p)[0][0]["center_C"])


def _set_centre(p: Plain, v: float, base: Plain) -> None:
    # the whole film shifts: every lump keeps its place relative to the structural one
    shift = v - _centre(p)
    for comps in _components(p):
        for c in comps:
            c["center_C"] += shift


def _main(key: str, scale: float = 1.0) -> tuple[Callable[[Plain], float],
                                                 Callable[[Plain, float, Plain], None]]:
    """A property of the main structural lump and of the electronic lump that follows it."""

    def get(p: Plain) -> float:
        return float(_components(p)[0][0][key]) * scale

    def put(p: Plain, v: float, base: Plain) -> None:
        structural, electronic = _components(p)
        structural[0][key] = v / scale
        electronic[0][key] = v / scale

    return get, put


def _early(key: str) -> tuple[Callable[[Plain], float], Callable[[Plain, float, Plain], None]]:
    """The early electronic lump (the non-congruent share)."""

    def get(p: Plain) -> float:
        comps = _components(p)
        if key == "lead_C":
            return _centre(p) - float(comps[1][1]["center_C"])
        if key == "weight":
            e = comps[1]
            return float(e[1]["weight"] / (e[0]["weight"] + e[1]["weight"]))
        return float(comps[1][1][key])

    def put(p: Plain, v: float, base: Plain) -> None:
        comps = _components(p)
        if key == "lead_C":
            comps[1][1]["center_C"] = _centre(p) - v
        elif key == "weight":
            e = comps[1]
            total = e[0]["weight"] + e[1]["weight"]
            if v != get(p):
                e[0]["weight"], e[1]["weight"] = total * (1.0 - v), total * v
        else:
            comps[1][1][key] = v

    return get, put


def _electronic_offset() -> tuple[Callable[[Plain], float], Callable[[Plain, float, Plain], None]]:
    def get(p: Plain) -> float:
        return float(_components(p)[1][0]["center_C"]) - _centre(p)

    def put(p: Plain, v: float, base: Plain) -> None:
        _components(p)[1][0]["center_C"] = _centre(p) + v

    return get, put


def _param(name: str, low: float, high: float, doc: str,
           access: tuple[Callable[[Plain], float], Callable[[Plain, float, Plain], None]],
           quantum: Callable[[Plain], float] | None = None) -> Parameter:
    return Parameter(name, low, high, doc, access[0], access[1], quantum)


def _film_model() -> Parameter:
    def get(p: Plain) -> float:
        return float(FILM_MODELS.index(p["film"]["model"]))

    def put(p: Plain, v: float, base: Plain) -> None:
        p["film"]["model"] = FILM_MODELS[int(round(v))]

    return Parameter("film_model", 0, len(FILM_MODELS) - 1, "the film's hysteresis structure "
                     "(plant.film.model; the value is its index in " + ", ".join(FILM_MODELS)
                     + ")", get, put, None, FILM_MODELS)


# In the order `family sample` prints them. The ranges are physical limits (what a rig of
# this kind can be), wider than any family should use; a family's bounds must lie inside.
PARAMETERS: tuple[Parameter, ...] = (
    _param("ambient_C", 5, 45, "lab (heat sink) temperature", _path("thermal", "ambient_C")),
    _param("tau_heating_s", 1, 600, "thermal time constant when heating",
           (lambda p: _tau(p, "heating"), _set_tau("heating"))),
    _param("tau_cooling_s", 1, 600, "thermal time constant when cooling",
           (lambda p: _tau(p, "cooling"), _set_tau("cooling"))),
    _param("dead_time_s", 0, 5, "transport delay, in whole internal steps",
           _path("thermal", "dead_time_s"), lambda p: float(p["thermal"]["internal_step_s"])),
    _param("heating_gain_C_per_A", 1, 1000, "static heating gain (incremental)",
           _path("thermal", "heating_gain_C_per_A")),
    _param("heating_offset_C", 0, 100, "static heating map's offset above the line",
           _path("thermal", "heating_offset_C")),
    _param("heating_knee_A", 1e-3, 1.2, "static heating map's knee",
           _path("thermal", "heating_knee_A")),
    _param("cooling_gain_C_per_A", 1, 1000, "static cooling gain",
           _path("thermal", "cooling_gain_C_per_A")),
    _param("transition_center_C", 20, 110, "structural transition centre (whole film shifts)",
           (_centre, _set_centre)),
    _param("transition_width_C", 0.05, 50, "sd of the grains' transition centres",
           _main("center_sd_C")),
    _param("hysteresis_gap_C", 0, 100, "heating-cooling gap of the major loop (2 x half-width)",
           _main("half_width_C", 2.0)),
    _param("hysteresis_spread_C", 0.05, 50, "sd of the relays' half-widths",
           _main("half_width_sd_C")),
    _param("electronic_offset_C", -20, 20, "electronic minus structural transition centre",
           _electronic_offset()),
    _param("noncongruent_fraction", 0, 0.9, "share of the electronic transition switching early",
           _early("weight")),
    _param("noncongruent_lead_C", -30, 30, "how much earlier that share switches",
           _early("lead_C")),
    _param("noncongruent_half_width_C", 0, 50, "that share's relay half-width",
           _early("half_width_C")),
    _param("transition_deflection_um", 1, 200, "deflection from 20 C to 85 C",
           _path("film", "transition_deflection_um")),
    _param("insulating_slope_um_per_C", -10, 10, "thermoelastic slope, monoclinic",
           _path("film", "insulating_slope_um_per_C")),
    _param("metallic_slope_um_per_C", -10, 10, "thermoelastic slope, rutile",
           _path("film", "metallic_slope_um_per_C")),
    _param("precursor_dip_um", 0, 100, "precursor bend-back before the rise",
           _path("film", "precursor_dip_um")),
    _param("precursor_lead_C", 0, 50, "how far ahead of the transition the precursor sits",
           _path("film", "precursor_lead_C")),
    _param("insulating_ohm_at_20C", 1, 1e9, "film resistance at 20 C",
           _path("film", "insulating_ohm_at_20C")),
    _param("activation_eV", 0, 2, "activation energy of the insulating branch",
           _path("film", "activation_eV")),
    _param("metallic_ohm_at_85C", 1, 1e9, "film resistance at 85 C",
           _path("film", "metallic_ohm_at_85C")),
    _param("metallic_tempco_per_C", -0.005, 0.005, "metallic branch's temperature coefficient",
           _path("film", "metallic_tempco_per_C")),
    _param("film_noise_V", 0, 1, "divider ADC noise (sd)", _path("noise", "film_V")),
    _param("psd_noise_um", 0, 100, "PSD noise, tip-referred (sd)", _path("noise", "psd_um")),
    _param("rtd_noise_ohm", 0, 100, "RTD noise (sd)", _path("noise", "rtd_ohm")),
    _param("film_offset_V", -0.1, 0.1, "divider ADC offset", _path("offsets", "film_V")),
    _param("psd_offset_um", -20, 20, "PSD zero misalignment", _path("offsets", "psd_um")),
    _param("rtd_offset_C", -5, 5, "RTD reading minus the film's temperature",
           _path("offsets", "rtd_C")),
    # the film's structure, and the parameters only the other structures read (last: the
    # results tables' earlier p_ columns keep their places)
    _film_model(),
    _param("gpi_cooling_width_ratio", 0.5, 4, "gpi: structural cooling / heating envelope width",
           _path("film", "gpi", "cooling_width_ratio")),
    _param("gpi_electronic_cooling_width_ratio", 0.5, 4, "gpi: the same, electronic",
           _path("film", "gpi", "electronic_cooling_width_ratio")),
    _param("kp_ramp_C", 0.01, 20, "kp: temperature span of each kernel's ramp",
           _path("film", "kp", "ramp_C")),
    _param("kp_min_half_width_C", 0, 20, "kp: smallest relay half width",
           _path("film", "kp", "min_half_width_C")),
    _param("interacting_structural_coupling_C", 0, 20, "interacting: mean-field coupling, "
           "structural", _path("film", "interacting", "structural_coupling_C")),
    _param("interacting_electronic_coupling_C", 0, 20, "interacting: mean-field coupling, "
           "electronic", _path("film", "interacting", "electronic_coupling_C")),
)
BY_NAME = {p.name: p for p in PARAMETERS}


# -- family files --------------------------------------------------------------------------------

@dataclass(frozen=True)
class FamilyFile:
    description: str = ""
    base: str = "../rig.yaml"
    seed_sets: dict[str, int] = num({}, ge=0, le=SEED_MAX)
    parameters: dict[str, Distribution] = field(default_factory=dict)


@dataclass(frozen=True)
class Draw:
    """One rig of a family: reproducible from (family, seed, index) alone."""

    family: str
    seed_set: str | None
    seed: int
    index: int
    values: Mapping[str, float]

    @property
    def key(self) -> str:
        return f"{self.family}/{self.seed}/{self.index}"

    def as_dict(self) -> dict[str, Any]:
        return {"family": self.family, "seed_set": self.seed_set, "seed": self.seed,
                "index": self.index, "values": dict(self.values), **self.options()}

    def options(self) -> dict[str, str]:
        """The named options of the draw ({"film_model": "gpi"}), from their codes."""
        return {p.name: p.choices[int(round(self.values[p.name]))] for p in PARAMETERS
                if p.choices is not None and p.name in self.values}


def _unit(seed: int, index: int, name: str) -> float:
    # here: numpy (0.15 s), only to draw
    import numpy as np

    rng = np.random.default_rng([seed, index, zlib.crc32(name.encode())])
    return float(rng.random())


@dataclass(frozen=True)
class Family:
    name: str
    path: Path
    description: str
    base: LoadedConfig
    seed_sets: Mapping[str, int]
    distributions: Mapping[str, Distribution]  # every parameter: unlisted ones fixed at base
    given: frozenset[str]  # the parameters the file lists
    sha256: str  # of the family file and its base config's text
    codes: Mapping[str, list[float]] = field(default_factory=dict)  # Choice: place -> code

    def seed_for(self, seed: int | str, purpose: str = "report") -> tuple[str | None, int]:
        """(seed set name or None, seed) for an integer or a seed set's name."""
        if isinstance(seed, str):
            if seed not in self.seed_sets:
                known = ", ".join(self.seed_sets) or "none"
                raise ConfigError(str(self.path), "seed_sets",
                                  f"no seed set {seed!r} (the family has: {known})")
            if purpose == "tuning" and seed == "held-out":
                raise ConfigError(str(self.path), "seed_sets.held-out",
                                  "held-out draws are never used for tuning: use 'design'")
            return seed, self.seed_sets[seed]
        if not 0 <= seed <= SEED_MAX:
            raise ConfigError(str(self.path), "seed", f"expected 0 .. {SEED_MAX}, got {seed}")
        if purpose == "tuning" and seed == self.seed_sets.get("held-out"):
            raise ConfigError(str(self.path), "seed_sets.held-out",
                              "held-out draws are never used for tuning: use 'design'")
        names = [k for k, v in self.seed_sets.items() if v == seed]
        return (names[0] if names else None), seed

    def draw(self, seed: int | str, index: int, purpose: str = "report") -> Draw:
        set_name, s = self.seed_for(seed, purpose)
        if not 0 <= index < MAX_DRAWS:
            raise ConfigError(str(self.path), "index",
                              f"expected 0 .. {MAX_DRAWS - 1}, got {index}")
        values = {}
        for p in PARAMETERS:
            dist = self.distributions[p.name]
            v = dist.ppf(_unit(s, index, p.name)) if not isinstance(dist, Fixed) else dist.value
            if isinstance(dist, Choice):
                v = self.codes[p.name][int(v)]
            values[p.name] = _quantise(p, v, self.base.rig)
        return Draw(self.name, set_name, s, index, values)

    def draws(self, seed: int | str, n: int, first: int = 0,
              purpose: str = "report") -> Iterator[Draw]:
        for i in range(first, first + n):
            yield self.draw(seed, i, purpose)

    def varying(self) -> list[str]:
        """The parameters whose distribution is not fixed, in PARAMETERS order."""
        return [p.name for p in PARAMETERS if not isinstance(self.distributions[p.name], Fixed)]

    def apply(self, draw: Draw) -> RigConfig:
        """The base rig with the draw's parameters, validated like a rig config file."""
        return apply_values(self.base.rig, draw.values, f"{self.path} (draw {draw.key})")

    def loaded(self, draw: Draw) -> LoadedConfig:
        """The draw's rig as a LoadedConfig beside the base file (its relative paths)."""
        return dataclasses.replace(self.base, rig=self.apply(draw))


def _quantise(p: Parameter, v: float, rig: RigConfig) -> float:
    if p.quantum is None:
        return v
    q = p.quantum(to_plain(rig.plant))
    return round(v / q) * q


def base_values(rig: RigConfig) -> dict[str, float]:
    plant = to_plain(rig.plant)
    return {p.name: p.get(plant) for p in PARAMETERS}


def apply_values(rig: RigConfig, values: Mapping[str, float], source: str) -> RigConfig:
    """`rig` with the plant parameters in `values`; raises ConfigError naming the parameter."""
    base = to_plain(rig.plant)
    plant = to_plain(rig.plant)
    for p in PARAMETERS:
        if p.name in values and values[p.name] != p.get(plant):
            p.set(plant, float(values[p.name]), base)
    try:
        built = build(PlantConfig, plant, source, "plant")
        return dataclasses.replace(rig, plant=built)
    except ValueError as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(source, "", str(exc)) from None


def _check_base(rig: RigConfig, source: str) -> None:
    film = rig.plant.film
    if len(film.structural) != 1 or len(film.electronic) != 2:
        raise ConfigError(source, "base", "a family's base rig needs one structural and two "
                          "electronic Preisach lumps (plant.film), as config/rig.yaml has; got "
                          f"{len(film.structural)} and {len(film.electronic)}")


def load_family(path: str | Path) -> Family:
    path = Path(path)
    data, text = read_yaml(path)
    spec = build(FamilyFile, data, str(path))
    for name in spec.seed_sets:
        if name not in SEED_SETS:
            raise ConfigError(str(path), f"seed_sets.{name}",
                              f"unknown seed set (expected {', '.join(SEED_SETS)})")
    if len(set(spec.seed_sets.values())) != len(spec.seed_sets):
        raise ConfigError(str(path), "seed_sets", "each seed set needs its own seed")
    base_path = Path(spec.base) if Path(spec.base).is_absolute() else path.parent / spec.base
    try:
        base = load_config(base_path)
    except ConfigError as exc:
        raise ConfigError(str(path), "base", str(exc)) from None
    _check_base(base.rig, str(path))
    defaults = base_values(base.rig)
    dists: dict[str, Distribution] = {}
    codes: dict[str, list[float]] = {}
    for name, dist in spec.parameters.items():
        p = BY_NAME.get(name)
        if p is None:
            raise ConfigError(str(path), f"parameters.{name}", "unknown parameter (expected "
                              f"one of: {', '.join(BY_NAME)})")
        if (p.choices is None) != (not isinstance(dist, Choice)):
            raise ConfigError(str(path), f"parameters.{name}.type",
                              "a named option takes `type: choice` (values: "
                              f"{', '.join(p.choices)})" if p.choices is not None
                              else "`type: choice` is for named options (film_model)")
        if isinstance(dist, Choice):
            assert p.choices is not None
            try:
                codes[name] = dist.codes(p.choices)
            except ValueError as exc:
                raise ConfigError(str(path), f"parameters.{name}", str(exc)) from None
            dists[name] = dist
            continue
        lo, hi = dist.bounds()
        for key, v in ((("value" if isinstance(dist, Fixed) else "low"), lo), ("high", hi)):
            if not p.low <= v <= p.high:
                raise ConfigError(str(path), f"parameters.{name}.{key}",
                                  f"expected within the parameter's physical range "
                                  f"{p.low:g} .. {p.high:g}, got {v:g}")
        dists[name] = dist
    for p in PARAMETERS:
        dists.setdefault(p.name, Fixed(defaults[p.name]))
    digest = hashlib.sha256(text.encode() + b"\0" + base.text.encode()).hexdigest()
    family = Family(path.stem, path, spec.description, base, dict(spec.seed_sets), dists,
                    frozenset(spec.parameters), digest, codes)
    _check_extremes(family)
    return family


def _check_extremes(family: Family) -> None:
    """Each parameter at its bounds, the others at their fixed values, makes a valid rig."""
    fixed = {n: d.value for n, d in family.distributions.items() if isinstance(d, Fixed)}
    rig = apply_values(family.base.rig, fixed, f"{family.path}: parameters")
    for name, dist in family.distributions.items():
        if isinstance(dist, Fixed):
            continue
        if isinstance(dist, Choice):  # every option, with the others at their fixed values
            for v in family.codes[name]:
                apply_values(rig, {name: v}, f"{family.path}: parameters.{name}")
            continue
        for v in dist.bounds():
            v = _quantise(BY_NAME[name], v, rig)
            apply_values(rig, {name: v}, f"{family.path}: parameters.{name}")


def find_family(name: str, config_dir: Path | None = None) -> Path:
    """A family file from a path, or a name looked up in `<config dir>/families/`, then among
    the package's families; a name found nowhere is a ConfigError naming each place tried."""
    if name.endswith((".yaml", ".yml")) or "/" in name:
        return Path(name)
    if config_dir is None:
        found = find_config()
        config_dir = found.parent if found is not None else defaults_dir()
    dirs = search_path(config_dir / "families", "families")
    path = find_in(dirs, f"{name}.yaml")
    if path is None:
        raise ConfigError("", "", f"unknown plant family {name!r} ({tried(dirs)})")
    return path
