"""Closed loops on N simulated rigs at once: the campaign fast path.

`run_batch` runs, for N points at once, what `vo2rig simulate` runs for one:
the simulated rig (`vo2rig.plant.batch.BatchRig`), the raw-channel conversion,
the self-sensing estimator, the safety checks, the reference program, the
control law with its feedforward, limits and anti-windup, the loop's output
limiter, on the virtual clock from tick 0. Every element is the scalar
pipeline's equations in the scalar pipeline's order, on arrays of points, so
a point's trajectory equals `simulate`'s to rounding (the tests hold the
deflections to 1e-9 um) and no tick runs Python per point.

What the batch path runs (anything else raises `NotImplementedError`; run
those points through `simulate`):

- deflection programs (`step`, `multisine`, with or without actuation noise);
- laws `pid` (`PidLaw`, every anti-windup mode) and the state-space laws
  `hinf-paper`, `hinf`, `hinf-integral` (`StateSpaceLaw`), bare or wrapped in
  the operating-point feedforward (`FeedforwardLaw`); points may have their
  own coefficients (and their own feedforward curve) but one law structure;
- both self-sensing models (polynomial, Preisach relays), one calibration per point;
- the simulated driver without injected faults (`driver.faults` empty).

Faults: the cycle's own list of checks (`vo2rig.loop.safety.Safety`: NaN,
temperature, film open/short, PSD saturation, deflection range, actuator
mismatch when on, stuck channel), run over arrays, and the estimator's latched
sensing fault end a point in the tick they trip, as the cycle does: its
outcome is "faulted" with the fault's code and time, its current is zero from
then on, and its metrics cover the ticks before the faulting one (the scalar
record also holds the faulting row).

Metrics are those of `vo2rig.experiments.metrics.run_metrics` over the
program's scored ticks, accumulated online (no per-tick arrays are kept unless
`keep` names them), so they equal the scalar run's to rounding; the scalar
pipeline computes them from the record's CSV (4 decimals), so its figures
differ from these in the fourth decimal.

Typical use by a campaign worker (one experiment x one controller x N draws)::

    points = prepare_batch(loaded, "multisine", "hinf", plants, models=models_per_draw)
    result = run_batch(loaded.rig, points)
    result.metrics[i]       # dict of point i, as SimulationResult.summary()["metrics"]
    result.outcome[i]       # "completed" | "faulted"; result.fault_code[i], fault_t_s[i]
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from vo2rig.config.rig import LoadedConfig, RigConfig
from vo2rig.control.base import Law
from vo2rig.control.feedforward import FeedforwardLaw
from vo2rig.control.laws import PidLaw, StateSpaceLaw
from vo2rig.drivers.config import SimDriverConfig
from vo2rig.experiments import definitions as defs
from vo2rig.experiments.bench import load_sensing_models
from vo2rig.experiments.controllers import bind_controller
from vo2rig.experiments.metrics import SaturationAccumulator, near_limit
from vo2rig.experiments.programs import MultisineProgram, StepProgram
from vo2rig.experiments.reach import current_limits
from vo2rig.loop import safety as sf
from vo2rig.loop.cycle import Program, convert, law_feedback
from vo2rig.loop.safety import OutputLimiter, Safety, SampleView
from vo2rig.plant.batch import BatchRig, BatchSample
from vo2rig.plant.config import PlantConfig
from vo2rig.sensing.estimator import Estimator
from vo2rig.sensing.model_file import SensingModels

KEEPABLE = ("reference", "deflection_self_um", "deflection_actual_um", "resistance_ohm",
            "temperature_C", "controller_A", "noise_A", "current_cmd_A")


@dataclass
class BatchPoints:
    """The N points of one batch: one plant, seed, law, program and calibration each."""

    plants: Sequence[PlantConfig]
    laws: Sequence[Law]
    programs: Sequence[Program]
    models: Sequence[SensingModels]
    seeds: Sequence[int | None] | None = None  # None: each plant's own seed
    # (hold_s, setpoints_um, settle_s) of a step experiment: the steady-state error
    step: tuple[float, Sequence[float], float] | None = None
    start_C: Sequence[float | None] | float | None = None  # None: the plants' initial_C

    def __post_init__(self) -> None:
        n = len(self.plants)
        for name in ("laws", "programs", "models"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"{name}: expected {n} entries (one per plant), got "
                                 f"{len(getattr(self, name))}")
        if self.seeds is not None and len(self.seeds) != n:
            raise ValueError(f"seeds: expected {n} entries, got {len(self.seeds)}")


@dataclass
class BatchResult:
    """Per point: the outcome, the fault (if any), the metrics and the kept traces."""

    outcome: list[str]
    fault_code: list[str | None]
    fault_t_s: list[float | None]
    ticks: np.ndarray  # ticks each point ran (the scored and unscored ones)
    metrics: list[dict[str, float | None]]
    samples: dict[str, np.ndarray] = field(default_factory=dict)  # name -> (N, ticks)
    invalid_samples: np.ndarray | None = None  # self-sensing samples flagged invalid


def prepare_batch(loaded: LoadedConfig, experiment: str, controller: str,
                  plants: Sequence[PlantConfig], *, seeds: Sequence[int | None] | None = None,
                  models: Sequence[SensingModels] | None = None,
                  program_seeds: Sequence[int | None] | None = None,
                  overrides: dict[str, Any] | None = None) -> BatchPoints:
    """The points of `experiment` x `controller` on each plant, built as `simulate` builds them.

    `models`: each point's self-sensing calibration (default: the rig's model file for
    all); the feedforward curve comes from it. `program_seeds`: the program seed per point
    (as `simulate --seed`; the multisine noise). `seeds`: the simulated rig's noise seeds.
    """
    rig = loaded.rig
    n = len(plants)
    if models is None:
        m = load_sensing_models(loaded)
        if m is None:
            raise ValueError("no self-sensing model: run `vo2rig calibrate` first")
        models = [m] * n
    exp = defs.load_experiment(defs.experiments_dir(loaded.path), experiment, overrides,
                               defs.rig_limits(rig, models[0]))
    if controller not in exp.controllers:
        raise ValueError(f"experiment {experiment!r} runs with {', '.join(exp.controllers)}, "
                         f"not {controller!r}")
    kind = defs.KINDS[exp.kind]
    pseeds = [None] * n if program_seeds is None else list(program_seeds)
    programs = [kind.program(exp.params, rig.loop.period_s, s) for s in pseeds]
    cdir = loaded.controller_dirs()
    # The batch reads a law's coefficients only (it never steps the object), so points
    # with the same calibration share one law.
    by_model: dict[int, Law] = {}
    laws: list[Law] = []
    for prog, mod in zip(programs, models, strict=True):
        if id(mod) not in by_model:
            law = bind_controller(controller, prog.mode, rig, cdir, mod.feedforward_arrays()).law
            if law is None:
                raise NotImplementedError(f"{controller}: open-loop points are not batched")
            by_model[id(mod)] = law
        laws.append(by_model[id(mod)])
    step = None
    if exp.kind == "step":
        p = exp.params
        step = (p.hold_s, p.setpoints_um, p.settle_s)
    return BatchPoints(plants, laws, programs, models, seeds, step)


# -- the laws --------------------------------------------------------------------------------


def _batch_law(laws: Sequence[Law]) -> Any:
    """The points' laws as one law over arrays (the law class's own `stack`)."""
    kinds = {type(law) for law in laws}
    if len(kinds) != 1:
        raise NotImplementedError(
            f"the points' laws are of different kinds ({', '.join(k.__name__ for k in kinds)})")
    kind = kinds.pop()
    if kind is FeedforwardLaw:
        ffs = [law for law in laws if isinstance(law, FeedforwardLaw)]
        return FeedforwardLaw.stack(ffs, _batch_law([law.inner for law in ffs]))
    if kind is StateSpaceLaw:
        return StateSpaceLaw.stack([law for law in laws if isinstance(law, StateSpaceLaw)])
    if kind is PidLaw:
        return PidLaw.stack([law for law in laws if isinstance(law, PidLaw)])
    raise NotImplementedError(f"{kind.__name__} has no batch form: run these points through "
                              "`simulate` (the batch path runs pid and the state-space laws, "
                              "with or without feedforward)")


# -- programs --------------------------------------------------------------------------------


def _reference_key(p: Program) -> object:
    if isinstance(p, MultisineProgram):  # the noise does not change the reference
        return ("multisine", tuple(p.frequencies_Hz), p.peak_amplitude_um, p.offset_um,
                p.sines_s, p.period_s, p.initial_s)
    if isinstance(p, StepProgram):
        return ("step", tuple(p.setpoints_um), p.hold_s, p.initial_um, p.initial_s)
    return id(p)


def _disturbance(p: Program, t_run: np.ndarray) -> np.ndarray:
    """p.disturbance at every t_run; for the multisine, its noise table indexed at once."""
    if isinstance(p, MultisineProgram):
        noise = np.asarray(p._noise, dtype=float)
        if noise.size == 0:
            return np.zeros(t_run.size)
        t = t_run - p.initial_s
        k = np.round(t / p.period_s).astype(np.int64)  # round half to even, as round()
        return np.where(t < 0.0, 0.0, noise[np.clip(k, 0, noise.size - 1)])
    if isinstance(p, StepProgram):
        return np.zeros(t_run.size)
    return np.array([p.disturbance(float(t)) for t in t_run])


def _program_arrays(programs: Sequence[Program], t_run: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(reference (G, T), reference group per point, disturbance (H, T), its group)."""
    ref_keys: dict[object, int] = {}
    dist_keys: dict[int, int] = {}
    refs: list[np.ndarray] = []
    dists: list[np.ndarray] = []
    rg, dg = [], []
    for p in programs:
        kr = _reference_key(p)
        if kr not in ref_keys:
            ref_keys[kr] = len(refs)
            refs.append(np.array([p.reference(float(t)) for t in t_run]))
        rg.append(ref_keys[kr])
        if id(p) not in dist_keys:
            dist_keys[id(p)] = len(dists)
            dists.append(_disturbance(p, t_run))
        dg.append(dist_keys[id(p)])
    return np.array(refs), np.array(rg), np.array(dists), np.array(dg)


# -- the loop --------------------------------------------------------------------------------


class _Metrics:
    """`run_metrics` accumulated tick by tick over each point's scored ticks."""

    def __init__(self, n: int, step: tuple[float, Sequence[float], float] | None,
                 limits_A: tuple[float, float] = (-math.inf, math.inf)) -> None:
        self.count = np.zeros(n)
        self.e2 = np.zeros(n)
        self.emax = np.zeros(n)
        self.ss2 = np.zeros(n)
        self.mean_u = np.zeros(n)
        self.m2_u = np.zeros(n)
        self.step = step
        if step is not None:
            self.win_sum = np.zeros((n, len(step[1])))
            self.win_n = np.zeros((n, len(step[1])))
            # whether the commanded current came near a limit in the window
            # (`metrics.steady_state_unsaturated`)
            self.win_near = np.zeros((n, len(step[1])), dtype=bool)
        self.limits_A = limits_A

    def add(self, scored: np.ndarray, t_scored: float | np.ndarray, e: np.ndarray,
            self_err: np.ndarray, u: np.ndarray, current_A: np.ndarray | None = None) -> None:
        w = scored.astype(float)
        self.count += w
        self.e2 += w * e * e
        self.emax = np.where(scored, np.maximum(self.emax, np.abs(e)), self.emax)
        self.ss2 += w * self_err * self_err
        # Welford, per point
        n = np.maximum(self.count, 1.0)
        delta = u - self.mean_u
        self.mean_u = np.where(scored, self.mean_u + delta / n, self.mean_u)
        self.m2_u = np.where(scored, self.m2_u + delta * (u - self.mean_u), self.m2_u)
        if self.step is not None:
            hold, setpoints, settle = self.step
            t = np.broadcast_to(np.asarray(t_scored, dtype=float), scored.shape)
            for i in range(len(setpoints)):
                end = (i + 1) * hold
                inw = scored & (t >= end - settle) & (t < end)
                if inw.any():
                    self.win_sum[:, i] += np.where(inw, e, 0.0)
                    self.win_n[:, i] += inw
                    if current_A is not None:
                        self.win_near[:, i] |= inw & near_limit(current_A, *self.limits_A)

    def result(self) -> list[dict[str, float | None]]:
        out = []
        for p in range(len(self.count)):
            n = self.count[p]
            nan = float("nan")
            m: dict[str, float | None] = {
                "rmse_um": float(np.sqrt(self.e2[p] / n)) if n else nan,
                "max_error_um": float(self.emax[p]) if n else nan,
                "steady_state_error_um": None,
                "effort_sd_ma": float(np.sqrt(self.m2_u[p] / n) * 1e3) if n else nan,
                "self_sensing_rmse_um": float(np.sqrt(self.ss2[p] / n)) if n else nan,
            }
            if self.step is not None:
                have = self.win_n[p] > 0
                errs = np.abs(self.win_sum[p][have] / self.win_n[p][have])
                m["steady_state_error_um"] = float(np.mean(errs)) if errs.size else nan
                free = have & ~self.win_near[p]
                free_errs = np.abs(self.win_sum[p][free] / self.win_n[p][free])
                m["steady_state_error_unsaturated_max_um"] = (float(np.max(free_errs))
                                                              if free_errs.size else None)
                m["steady_state_steps_unsaturated"] = float(free_errs.size)
            out.append(m)
        return out


class BatchSensing:
    """Steps 2 to 4 of the cycle's tick for N rigs, with the cycle's own functions: the
    conversion (`vo2rig.loop.cycle.convert`), the sample the checks see, the one list of
    checks (`vo2rig.loop.safety.Safety`) and the output limiter (`OutputLimiter`), each
    over arrays with one entry per rig."""

    def __init__(self, rig: RigConfig, n: int, self_sensing: bool) -> None:
        self.channels = rig.channels
        self.safety = Safety(rig.safety, self_sensing=self_sensing)
        self.limiter = OutputLimiter(rig.safety, rig.loop.period_s)
        self.limiter.reset(np.zeros(n))
        self.sample = SampleView()
        # the fault codes `check` numbers: the checks', then the estimator's latched fault
        self.codes = (*self.safety.codes, sf.SENSING)

    def convert(self, t: float, raw: BatchSample) -> SampleView:
        s = self.sample
        convert(s, self.channels, raw.film_V, raw.psd_V, raw.rtd_ohm)
        s.t_s = t
        s.current_A = self.limiter.last  # commanded while this sample was taken
        s.current_prev_A = self.limiter.before
        s.current_meas_A = raw.current_A
        s.flags = raw.flags
        return s

    def check(self, sensing_fault: np.ndarray | None = None) -> np.ndarray:
        """Per rig 1 + the index in `codes` of the first fault, 0 if none (the cycle's order:
        the checks, then the estimator's latched fault)."""
        code = self.safety.first(self.sample)
        if sensing_fault is not None:
            code = np.where((code == 0) & sensing_fault, len(self.codes), code)
        return code

    def limit(self, want: np.ndarray, active: np.ndarray) -> np.ndarray:
        """The loop's output limiter; zero on the rigs no longer running."""
        lim = self.limiter
        lim.last = u = np.where(active, lim.apply(want), 0.0)
        return u


def run_batch(rig: RigConfig, points: BatchPoints, *,
              keep: Sequence[str] = ()) -> BatchResult:
    """Run every point's experiment to its end on the virtual clock, all points at once.

    `rig` gives what the points share (loop period, channels, safety limits, sensing
    settings); `points` what each has of its own (plant, seed, law, program, calibration).
    `keep` names per-tick traces to return in `BatchResult.samples` (any of KEEPABLE;
    each is N x ticks doubles). Raises NotImplementedError for what has no batch form
    (see the module docstring) and ValueError for inconsistent points.

    Metrics per point: rmse_um, max_error_um, steady_state_error_um (steps; else None),
    effort_sd_ma, self_sensing_rmse_um (NaN when no tick was scored), scored_from_s and
    ticks (the rows the scalar record would hold). Cost: a period is a few hundred numpy
    calls whatever N is, plus work linear in N; memory is 3.4 MB per distinct film (its
    Everett tables): split a batch of many distinct films into chunks of about 100.
    """
    sim = rig.driver.options
    if rig.driver.type != "sim" or not isinstance(sim, SimDriverConfig):
        raise ValueError("run_batch runs the simulated rig: expected driver type 'sim'")
    if sim.faults:
        raise NotImplementedError("injected driver faults have no batch form")
    if rig.sensing.drift_monitor == "on" and rig.sensing.drift_action == "fault":
        raise NotImplementedError("the sensing_drift fault (sensing.drift_action: fault) has no "
                                  "batch form")
    bad = [k for k in keep if k not in KEEPABLE]
    if bad:
        raise ValueError(f"keep: unknown trace {bad[0]!r} (expected any of {KEEPABLE})")
    modes = {p.mode for p in points.programs}
    if modes != {"deflection"}:
        raise NotImplementedError(f"only deflection programs are batched, not {sorted(modes)}")
    n = len(points.plants)
    period = rig.loop.period_s
    seeds = points.seeds
    if seeds is None and sim.seed is not None:
        seeds = [sim.seed] * n
    rigs = BatchRig(points.plants, rig.channels, period, seeds)
    rigs.reset(sim.start_C if points.start_C is None else points.start_C)
    law = _batch_law(points.laws)
    est = Estimator.stack(points.models, rig.sensing)
    durations = np.array([p.duration_s for p in points.programs])
    scored_from = np.array([getattr(p, "scored_from_s", 0.0) for p in points.programs])
    # tick k runs the program at t_run = k * period while t_run < duration
    n_ticks = int(max(math.ceil(d / period) + 1 for d in durations))
    t_run_all = np.arange(n_ticks) * period
    refs, rgroup, dists, dgroup = _program_arrays(points.programs, t_run_all)
    metrics = _Metrics(n, points.step, current_limits(rig))
    saturation = SaturationAccumulator(n, *current_limits(rig), rig.control.saturation.margin_A)
    samples = {k: np.full((n, n_ticks), np.nan) for k in keep}
    active = np.ones(n, dtype=bool)
    outcome: list[str] = ["running"] * n
    fault_code: list[str | None] = [None] * n
    fault_t: list[float | None] = [None] * n
    ticks = np.zeros(n, dtype=np.int64)
    sensing = BatchSensing(rig, n, self_sensing=True)
    zeros = np.zeros(n)
    law.reset(zeros)

    for k in range(n_ticks):
        t = k * period
        if k:
            rigs.advance()
        raw = rigs.sample()
        s = sensing.convert(t, raw)
        resistance, temperature, actual = s.resistance_ohm, s.temperature_C, s.deflection_actual_um
        y_self = est.update(resistance, temperature)
        s.deflection_self_um = y_self
        code = sensing.check(est.faulted)
        tripped = active & (code != 0)
        ended = active & (t_run_all[k] >= durations) & ~tripped
        for p in np.flatnonzero(tripped):
            outcome[p], fault_code[p], fault_t[p] = "faulted", sensing.codes[code[p] - 1], t
        for p in np.flatnonzero(ended):
            outcome[p] = "completed"
        active &= ~(tripped | ended)
        if not active.any():
            break
        ticks += active
        # reference and law (every point steps; ended ones are masked out below)
        r = refs[rgroup, k]
        e = r - y_self
        command = law.step(e, y_self)
        noise = dists[dgroup, k]
        # the loop's output limiter: slew, then the current limit
        u = sensing.limit(command + noise, active)
        law.applied(law_feedback(sensing.safety.actuator, t, raw.current_A, u, noise))
        rigs.set_current(u)
        t_sc = t_run_all[k] - scored_from
        scored = active & (t_run_all[k] >= scored_from - 1e-9)
        metrics.add(scored, t_sc, r - actual, y_self - actual, command, u)
        saturation.add(scored, r - actual, u)
        for name in keep:
            value = {"reference": r, "deflection_self_um": y_self,
                     "deflection_actual_um": actual, "resistance_ohm": resistance,
                     "temperature_C": temperature, "controller_A": command,
                     "noise_A": noise, "current_cmd_A": u}[name]
            samples[name][:, k] = np.where(active, value, np.nan)
    scores = metrics.result()
    for m, sat in zip(scores, saturation.result(), strict=True):
        m.update(sat)
    for i, m in enumerate(scores):  # as the scalar run's metrics.json has them
        m["scored_from_s"] = float(scored_from[i])
        m["ticks"] = int(ticks[i]) + int(outcome[i] == "faulted")  # + the faulting row
    return BatchResult(outcome, fault_code, fault_t, ticks, scores, samples)
