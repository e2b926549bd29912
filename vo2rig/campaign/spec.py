"""Campaign files: which draws, controllers, experiments and noise seeds, and how to calibrate.

A campaign (`config/campaigns/NAME.yaml`) is the product
draws x noise seeds x experiments x controllers; every point is one run of the real
pipeline on the draw's rig (`vo2rig.campaign.points`)::

    description: ...
    family: ../families/lab-spread.yaml   # relative to this file (or a name in ../families/)
    seed_set: held-out                    # or an integer seed
    draws: 500                            # indices first_draw .. first_draw + draws - 1
    first_draw: 0
    purpose: report                       # or tuning: held-out draws are refused
    controllers: [pid, hinf-paper, hinf, hinf-integral, cascade]
    baseline: pid                         # paired differences are against it
    baselines: [pid, hinf-paper]          # or several: paired shares against each
    experiments: [step, multisine, multisine-noise]
    overrides: {step: {hold_s: 5.0}}      # per experiment, as `--set`
    noise_seeds: [1]                      # sensor and actuation noise: common to every draw
    calibration: {rate_C_per_s: 0.2, hold_s: 20.0, settle_s: 30.0, seed: 1,
                  reversal_curves: true}
    unbounded_error_um: 35.0              # a completed run with max error above is unbounded
    keep_records: false                   # true: every run's record under OUT/records/
    engine: scalar                        # or batch (numpy, N draws at once; batch_size: 50)

`load_campaign(path)` checks everything a run needs before any point starts: the family,
the experiment files with their overrides against the base rig, the controller names.

`Campaign.depends` is what a finished point's result depends on, in three parts:
`common` (the family file with its base rig, the draws' seed, the calibration settings
and the sweep files), per experiment (its file and overrides) and per controller (its
file, or "designed per draw" for `cascade`, and the engine that runs it). An output
directory keeps its points when the campaign file grows (more controllers, experiments,
draws, noise seeds) and refuses to resume when a part a finished point used changed
(`merge_depends`).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from vo2rig.campaign.points import PER_DRAW_DESIGN
from vo2rig.config.builtin import find_in
from vo2rig.config.files import read_yaml
from vo2rig.config.schema import DAY_S, SEED_MAX, ConfigError, build, num, to_plain
from vo2rig.experiments import definitions as defs
from vo2rig.plant.family import MAX_DRAWS, Family, find_family, load_family


@dataclass(frozen=True)
class CalibrationSettings:
    """The calibration each draw gets: `sweep`, `sweep-minor`, `sweep-forc`, these overrides.

    The default 0.2 C/s: on the nominal rig its fit errors match the 0.05 C/s of `vo2rig
    calibrate` (the simulated film is rate independent, with no heater-to-film lag), and
    slow lab-spread stages still follow it; 0.5 C/s fits as well on the nominal rig but
    clamps the current of slow stages, which the calibration refuses (docs/howto/campaigns.md).
    """

    rate_C_per_s: float = num(0.2, ge=1e-3, le=5)
    hold_s: float = num(20.0, ge=0, le=DAY_S)
    settle_s: float = num(30.0, ge=0, le=DAY_S)
    seed: int = num(1, ge=0, le=SEED_MAX)  # the sensor noise during calibration
    # the reversal curves (`sweep-forc`), as `vo2rig calibrate` records them: the self-sensing
    # Preisach weights and the deflection-temperature model (`cascade`) are fitted on them.
    # false: without them (`calibrate --no-reversal-curves`): the self-sensing Preisach weights
    # are the assumed level-set ones, no `cascade` model, much less CPU (docs/howto/campaigns.md)
    reversal_curves: bool = True
    # a stage that cannot hold the cycles' 85 C peak at its current limit is calibrated once
    # more with the peak its failed major loop suggests, as `calibrate --peak-C auto` (a lab
    # runs the same cycles to what its stage reaches); false: such draws are
    # `calibration-failed`
    adapt_peak: bool = True


@dataclass(frozen=True)
class CampaignFile:
    family: str
    draws: int = num(ge=1, le=MAX_DRAWS)
    controllers: tuple[str, ...] = num(min_items=1, max_items=50)
    experiments: tuple[str, ...] = num(min_items=1, max_items=50)
    description: str = ""
    seed_set: str | int = "held-out"
    first_draw: int = num(0, ge=0, lt=MAX_DRAWS)
    purpose: Literal["report", "tuning"] = "report"
    baseline: str | None = None
    # paired comparisons against each (default: [baseline]); `baseline` stays the first
    baselines: tuple[str, ...] | None = num(None, min_items=1, max_items=10)
    overrides: dict[str, dict[str, Any]] = field(default_factory=dict)
    noise_seeds: tuple[int, ...] = num((1,), ge=0, le=SEED_MAX, min_items=1, max_items=1000)
    calibration: CalibrationSettings = field(default_factory=CalibrationSettings)
    unbounded_error_um: float = num(35.0, gt=0, le=1000)
    keep_records: bool = False
    # scalar: every point through `simulate` (the daemon's loop, run records); batch: the
    # points of one experiment x controller x noise seed on up to batch_size draws at once
    # through `vo2rig.experiments.batch` (numpy, no records; metrics equal to rounding)
    engine: Literal["scalar", "batch"] = "scalar"
    batch_size: int = num(50, ge=1, le=10000)

    def __post_init__(self) -> None:
        if self.engine == "batch" and self.keep_records:
            raise ValueError("keep_records: the batch engine writes no run records")


@dataclass(frozen=True)
class Point:
    """One run: (draw, noise seed, experiment, controller)."""

    index: int
    noise_seed: int
    experiment: str
    controller: str

    @property
    def id(self) -> str:
        return f"{self.index}:{self.noise_seed}:{self.experiment}:{self.controller}"


@dataclass(frozen=True)
class Campaign:
    name: str
    path: Path
    spec: CampaignFile
    family: Family
    seed: int
    seed_set: str | None
    fingerprint: str  # sha256 of `depends`
    depends: dict[str, Any] = field(default_factory=dict)

    @property
    def indices(self) -> range:
        return range(self.spec.first_draw, self.spec.first_draw + self.spec.draws)

    @property
    def baselines(self) -> tuple[str, ...]:
        """The controllers paired differences are against, the first the `baseline`."""
        s = self.spec
        if s.baselines:
            return s.baselines
        return (s.baseline or s.controllers[0],)

    @property
    def baseline(self) -> str:
        return self.spec.baseline or self.baselines[0]

    def points(self) -> list[Point]:
        """Every point, in the table's order: draw, noise seed, experiment, controller."""
        s = self.spec
        return [Point(i, n, e, c) for i in self.indices for n in s.noise_seeds
                for e in s.experiments for c in s.controllers]

    def points_of(self, index: int) -> list[Point]:
        s = self.spec
        return [Point(index, n, e, c) for n in s.noise_seeds for e in s.experiments
                for c in s.controllers]


def _file_sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest() if path.exists() else "missing"


def load_campaign(path: str | Path) -> Campaign:
    # here: 0.5 s (the control laws), only to check the names
    from vo2rig.experiments.controllers import CONTROLLERS

    path = Path(path)
    data, _text = read_yaml(path)
    spec = build(CampaignFile, data, str(path))
    src = str(path)
    try:
        fam_path = (find_family(spec.family, path.parent.parent)
                    if not spec.family.endswith((".yaml", ".yml")) and "/" not in spec.family
                    else path.parent / spec.family)
    except ConfigError as exc:
        raise ConfigError(src, "family", exc.detail) from None
    if not fam_path.exists():
        raise ConfigError(src, "family", f"no family file {fam_path}")
    family = load_family(fam_path)
    seed_set, seed = family.seed_for(spec.seed_set, spec.purpose)
    entries: tuple[tuple[str, tuple[Any, ...]], ...] = (
        ("controllers", spec.controllers), ("experiments", spec.experiments),
        ("noise_seeds", spec.noise_seeds))
    for key, items in entries:
        if len(set(items)) != len(items):
            raise ConfigError(src, key, "each entry once")
    for i, c in enumerate(spec.controllers):
        if c not in CONTROLLERS or CONTROLLERS[c].mode != "deflection":
            known = ", ".join(n for n, v in CONTROLLERS.items() if v.mode == "deflection")
            raise ConfigError(src, f"controllers[{i}]", f"expected one of {known}, got {c!r}")
    if spec.baseline is not None and spec.baseline not in spec.controllers:
        raise ConfigError(src, "baseline", f"expected one of the campaign's controllers, got "
                          f"{spec.baseline!r}")
    for i, b in enumerate(spec.baselines or ()):
        if b not in spec.controllers:
            raise ConfigError(src, f"baselines[{i}]", f"expected one of the campaign's "
                              f"controllers, got {b!r}")
    if spec.baselines and len(set(spec.baselines)) != len(spec.baselines):
        raise ConfigError(src, "baselines", "each entry once")
    if spec.baselines and spec.baseline is not None and spec.baselines[0] != spec.baseline:
        raise ConfigError(src, "baselines", f"the first is the baseline: expected "
                          f"{spec.baseline!r} first, got {spec.baselines[0]!r}")
    if "cascade" in spec.controllers and not spec.calibration.reversal_curves:
        raise ConfigError(src, "calibration.reversal_curves", "cascade is designed from the "
                          "reversal curves' hysteresis model: expected true with cascade")
    for name in spec.overrides:
        if name not in spec.experiments:
            raise ConfigError(src, f"overrides.{name}", "not one of the campaign's experiments")
    base = family.base
    exp_dir = defs.experiments_dir(base.path)
    limits = defs.rig_limits(base.rig, None)
    for i, name in enumerate(spec.experiments):
        try:
            defs.check_name(name)
            exp = defs.load_experiment(exp_dir, name, dict(spec.overrides.get(name, {})), limits)
        except ConfigError as exc:
            raise ConfigError(src, f"experiments[{i}]", str(exc)) from None
        if exp.kind not in ("step", "multisine"):
            raise ConfigError(src, f"experiments[{i}]", f"expected a deflection experiment "
                              f"(step or multisine kind), got kind {exp.kind!r}")
        for c in spec.controllers:
            if c not in exp.controllers:
                raise ConfigError(src, f"experiments[{i}]",
                                  f"{name} does not run with controller {c!r}")
    depends = depends_for(to_plain(spec), family, seed, seed_set)
    return Campaign(path.stem, path, spec, family, seed, seed_set, _sha_json(depends), depends)


# calibration settings added later whose default is not what earlier campaigns ran:
# a directory written before `adapt_peak` existed left weak stages `calibration-failed`
_BEFORE_SETTING = {"adapt_peak": False}


def _calibration_settings(written: dict[str, Any]) -> dict[str, Any]:
    """The calibration settings a spec ran with (settings added since: as before them)."""
    return {**to_plain(CalibrationSettings()), **_BEFORE_SETTING, **written}


def _sha_json(data: Any) -> str:
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()


class _Files:
    """The experiment and controller files a campaign's points use (the base rig's own, then
    the package's), by name."""

    def __init__(self, family: Family) -> None:
        self.experiments = defs.experiments_dir(family.base.path)
        self.controllers = family.base.controller_dirs()

    def experiment(self, name: str) -> Path:
        return find_in(self.experiments, f"{name}.yaml") or self.experiments[0] / f"{name}.yaml"

    def controller(self, name: str) -> Path:
        return find_in(self.controllers, f"{name}.yaml") or self.controllers[0] / f"{name}.yaml"


def depends_for(spec: dict[str, Any], family: Family, seed: int,
                seed_set: str | None) -> dict[str, Any]:
    """What the points of campaign `spec` (as `to_plain` gives it) depend on (module doc)."""
    files = _Files(family)
    overrides = spec.get("overrides") or {}
    common = {"family": family.sha256, "seed": seed, "seed_set": seed_set,
              "calibration": _calibration_settings(spec["calibration"]),
              "sweep": _file_sha(files.experiment("sweep")),
              "sweep-forc": _file_sha(files.experiment("sweep-forc"))}
    experiments = {e: {"file": _file_sha(files.experiment(e)),
                       "overrides": overrides.get(e, {})} for e in spec["experiments"]}
    controllers = {}
    for c in spec["controllers"]:
        per_draw = c in PER_DRAW_DESIGN
        controllers[c] = {
            "file": "designed per draw" if per_draw else _file_sha(files.controller(c)),
            "engine": spec.get("engine", "scalar")}
    plain: dict[str, Any] = json.loads(json.dumps(
        {"format": 2, "common": common, "experiments": experiments,
         "controllers": controllers}))  # as campaign.json holds it
    return plain


def _legacy_depends(meta: dict[str, Any], family: Family) -> dict[str, Any] | None:
    """The `depends` of a directory written before them (one fingerprint of the whole
    campaign file), or None when that fingerprint does not match the files as they are."""
    spec = meta.get("spec")
    if not isinstance(spec, dict) or "seed" not in meta:
        return None
    files = _Files(family)
    try:
        old = {"campaign": spec, "family": family.sha256,
               "experiments": {e: _file_sha(files.experiment(e)) for e in spec["experiments"]},
               "controllers": {c: _file_sha(files.controller(c)) for c in spec["controllers"]},
               "sweep": _file_sha(files.experiment("sweep"))}
        if _sha_json(old) != meta.get("fingerprint"):
            return None
        depends = depends_for(spec, family, meta["seed"], meta.get("seed_set"))
    except (KeyError, TypeError, ValueError, OSError):
        return None
    # that format did not hash the reversal-curve sweep: what the campaign ran it with is
    # taken to be the file as it is now
    return depends


def merge_depends(campaign: Campaign, meta: dict[str, Any], where: str) -> dict[str, Any]:
    """`depends` of an output directory that grows by this campaign, or a ConfigError
    naming what a finished point depended on and that changed."""
    old = meta.get("depends")
    if not isinstance(old, dict) or old.get("format") != 2:
        old = _legacy_depends(meta, campaign.family)
    if old is None:
        raise ConfigError(where, "campaign.json", "this directory holds another campaign (or "
                          "this one before its files changed): use a new --out")
    new = campaign.depends
    common = dict(old["common"])  # settings added since: their defaults
    common["calibration"] = _calibration_settings(common.get("calibration", {}))
    old = {**old, "common": common}
    changed = []
    for key, name in (("family", "the family or its base rig"), ("seed", "the draws' seed"),
                      ("seed_set", "the seed set"), ("calibration", "calibration settings"),
                      ("sweep", "sweep.yaml"), ("sweep-forc", "sweep-forc.yaml")):
        if old["common"].get(key) != new["common"][key]:
            changed.append(name)
    # `cascade` under `engine: batch` ran scalar before it had a batch form: a directory
    # holding such points goes on with them scalar (one engine per controller in a table)
    kept = {name: old["controllers"][name] for name, dep in new["controllers"].items()
            if name in PER_DRAW_DESIGN
            and old["controllers"].get(name) == {**dep, "engine": "scalar"}}
    new = {**new, "controllers": {**new["controllers"], **kept}}
    for part in ("experiments", "controllers"):
        for name, dep in new[part].items():
            if name in old[part] and old[part][name] != dep:
                what = ("file, overrides" if part == "experiments" else "file, engine")
                changed.append(f"{part[:-1]} {name} ({what})")
    if changed:
        raise ConfigError(where, "campaign.json", "this directory holds another campaign (or "
                          f"this one before its files changed): changed {', '.join(changed)}; "
                          "the finished points depend on them: use a new --out")
    return {**new, "experiments": {**old["experiments"], **new["experiments"]},
            "controllers": {**old["controllers"], **new["controllers"]}}
