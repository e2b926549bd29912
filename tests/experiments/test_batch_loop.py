"""Closed loops on the batch rig against the scalar pipeline (`simulate`), point by point;
`cascade` with per-point designs, N = 1 against N = 64."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from vo2rig.clock import VirtualClock
from vo2rig.config.rig import LoadedConfig, load_config
from vo2rig.control.store import (
    cascade_fingerprint,
    find_controller,
    hysteresis_fingerprint,
    load_cascade,
    save_cascade,
)
from vo2rig.experiments.batch import KEEPABLE, prepare_batch, run_batch
from vo2rig.experiments.bench import Bench, load_sensing_models
from vo2rig.experiments.controllers import actuation_params
from vo2rig.loop.cycle import Request, TickRecord
from vo2rig.plant.config import PlantConfig, PreisachComponent
from vo2rig.sensing.model_file import SensingModels

REPO = Path(__file__).resolve().parents[2]
LOADED = load_config(REPO / "config" / "rig.yaml")
SHORT_STEP = {"setpoints_um": [20.0, 40.0], "hold_s": 10.0, "initial_s": 30.0,
              "settle_s": 4.0}
SHORT_NOISY = {"duration_s": 40.0, "initial_s": 15.0, "noise_max_A": 0.01}
FIELDS = {"reference": "reference", "deflection_self_um": "deflection_self_um",
          "deflection_actual_um": "deflection_actual_um", "temperature_C": "temperature_C",
          "resistance_ohm": "resistance_ohm", "controller_A": "controller_A",
          "noise_A": "noise_A", "current_cmd_A": "current_cmd_A"}
TOL_UM = 1e-9


def _plants() -> list[PlantConfig]:
    p0 = LOADED.rig.plant
    th = p0.thermal
    return [
        p0,
        replace(p0, thermal=replace(th, delta_heating=0.6, delta_cooling=-0.5, tau_s=22.0,
                                    heating_gain_C_per_A=46.0, dead_time_s=0.25 + 0.015625)),
        replace(p0, seed=8, thermal=replace(th, tau_s=31.0, dead_time_s=0.5, ambient_C=23.0),
                noise=replace(p0.noise, psd_um=0.25, film_V=1e-4)),
    ]


def _scalar(loaded: LoadedConfig, experiment: str, controller: str, plant: PlantConfig,
            seed: int | None, overrides: dict[str, Any], tmp: Path) -> tuple[dict[str, Any],
                                                                            dict[str, Any]]:
    """One point through the scalar pipeline, as `simulate` runs it, with the full-precision
    tick records (the run's CSV rounds them) and the run's own metrics."""
    loaded = replace(loaded, rig=replace(loaded.rig, plant=plant))
    bench = Bench(loaded, VirtualClock(), runs_dir=str(tmp), sim_seed=seed)
    prepared = bench.prepare(experiment, controller, overrides, seed)
    rows: dict[str, list[float]] = {k: [] for k in FIELDS}

    def capture(rec: TickRecord) -> None:
        if bench.cycle.run is prepared.run:
            for k, attr in FIELDS.items():
                rows[k].append(getattr(rec, attr))

    bench.cycle.listeners.append(capture)
    bench.open()
    try:
        bench.cycle.submit(Request("start", prepared.run))
        bench.runner.run(until=lambda c: prepared.done)
    finally:
        bench.close()
    trace = {k: np.asarray(v) for k, v in rows.items()}
    return trace, {"outcome": prepared.run.outcome, "metrics": prepared.metrics,
                   "fault": prepared.run.fault}


def _check(experiment: str, controller: str, plants: list[PlantConfig], seeds: list[int],
           overrides: dict[str, Any], tmp: Path) -> None:
    points = prepare_batch(LOADED, experiment, controller, plants, seeds=seeds,
                           program_seeds=seeds, overrides=overrides)
    res = run_batch(LOADED.rig, points, keep=KEEPABLE)
    for i, (plant, seed) in enumerate(zip(plants, seeds, strict=True)):
        trace, run = _scalar(LOADED, experiment, controller, plant, seed, overrides, tmp)
        n = len(trace["reference"])
        assert res.outcome[i] == run["outcome"] == "completed"
        assert res.ticks[i] == n
        for key in ("deflection_actual_um", "deflection_self_um", "reference"):
            got = res.samples[key][i, :n]
            assert np.max(np.abs(got - trace[key])) <= TOL_UM, (i, key)
        for key in ("controller_A", "current_cmd_A", "noise_A"):
            assert np.max(np.abs(res.samples[key][i, :n] - trace[key])) <= 1e-10, (i, key)
        assert np.max(np.abs(res.samples["temperature_C"][i, :n] - trace["temperature_C"])) \
            <= 1e-9
        # metrics: the scalar run scores its CSV (4 decimals), the batch the exact values
        for key, value in run["metrics"].items():
            if key in res.metrics[i] and value is not None:
                assert res.metrics[i][key] == pytest.approx(value, abs=2e-3, rel=1e-3), key
        assert res.metrics[i]["ticks"] == run["metrics"]["ticks"] == n
        assert (res.metrics[i]["steady_state_error_um"] is None) == (
            run["metrics"]["steady_state_error_um"] is None)


@pytest.mark.slow
def test_batch_pid_step_matches_the_scalar_loop(tmp_path: Path) -> None:
    _check("step", "pid", _plants()[:2], [3, 4], SHORT_STEP, tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["pid", "hinf-paper", "hinf", "hinf-integral"])
def test_batch_laws_match_the_scalar_loop_on_noisy_multisine(controller: str,
                                                             tmp_path: Path) -> None:
    _check("multisine-noise", controller, _plants(), [1, 2, 5], SHORT_NOISY, tmp_path)


@pytest.mark.slow
def test_batch_step_with_a_different_film_matches(tmp_path: Path) -> None:
    p0 = LOADED.rig.plant
    film = replace(p0.film, structural=(PreisachComponent(center_C=64.0, half_width_C=3.5),),
                   precursor_dip_um=4.0)
    _check("step", "hinf", [p0, replace(p0, film=film)], [1, 9], SHORT_STEP, tmp_path)


def test_a_fault_ends_only_its_point() -> None:
    """A point that starts above the temperature limit trips at once; the other runs on."""
    tiny = {"setpoints_um": [12.0], "hold_s": 2.0, "initial_s": 2.0, "settle_s": 1.0}
    p0 = LOADED.rig.plant
    points = prepare_batch(LOADED, "step", "pid", [p0, p0], overrides=tiny)
    points.start_C = [None, 95.0]
    res = run_batch(LOADED.rig, points, keep=["current_cmd_A"])
    assert res.outcome == ["completed", "faulted"]
    assert res.fault_code == [None, "over_temperature"] and res.fault_t_s[1] == 0.0
    assert list(res.ticks) == [32, 0]
    assert np.all(np.isnan(res.samples["current_cmd_A"][1]))
    assert res.metrics[0]["rmse_um"] is not None and np.isnan(res.metrics[1]["rmse_um"])


def test_laws_without_a_batch_form_are_refused() -> None:
    points = prepare_batch(LOADED, "step", "pid", [LOADED.rig.plant], overrides=SHORT_STEP)
    points.laws = [object()]  # type: ignore[list-item]
    with pytest.raises(NotImplementedError, match="no batch form"):
        run_batch(LOADED.rig, points)


@pytest.mark.slow
def test_a_quantised_steady_film_does_not_trip_in_either_loop(tmp_path: Path) -> None:
    """A noise-free film ADC (125 uV LSB) repeats its code at the step's steady states for
    longer than stuck_s: neither loop calls it stuck (loop.safety.Stuck), and they agree."""
    p0 = LOADED.rig.plant
    quiet = replace(p0, noise=replace(p0.noise, film_V=0.0))
    hold = {**SHORT_STEP, "hold_s": 20.0}
    _check("step", "hinf", [quiet], [3], hold, tmp_path)
    points = prepare_batch(LOADED, "step", "hinf", [quiet], seeds=[3], program_seeds=[3],
                           overrides=hold)
    r = run_batch(LOADED.rig, points, keep=["resistance_ohm"]).samples["resistance_ohm"][0]
    r = r[~np.isnan(r)]
    runs, longest = 0, 0
    for a, b in zip(r, r[1:], strict=False):
        runs = runs + 1 if a == b else 0
        longest = max(longest, runs)
    assert longest * LOADED.rig.loop.period_s > LOADED.rig.safety.stuck_s


def test_the_same_draws_through_one_rig_and_64_give_the_same_records(tmp_path: Path) -> None:
    """64 noise draws of a short noisy multisine through the batch engine (N = 64) and two
    of them through the scalar tick (N = 1, `simulate`'s path): the same outcome and ticks,
    the same commanded current and self-sensed deflection. The law, the estimator, the
    checks and the limiter are the same functions; the simulated rigs are not (the batch
    rig sums its thermal and film model in another order), so the traces agree to 1e-9 um
    and 1e-10 A rather than bit for bit."""
    seeds = list(range(1, 65))
    overrides = {"duration_s": 8.0, "initial_s": 3.0, "noise_max_A": 0.01}
    points = prepare_batch(LOADED, "multisine-noise", "hinf-paper", [LOADED.rig.plant] * 64,
                           seeds=seeds, program_seeds=seeds, overrides=overrides)
    res = run_batch(LOADED.rig, points, keep=KEEPABLE)
    assert res.outcome == ["completed"] * 64
    for i in (0, 63):
        trace, run = _scalar(LOADED, "multisine-noise", "hinf-paper", LOADED.rig.plant,
                             seeds[i], overrides, tmp_path)
        n = len(trace["reference"])
        assert run["outcome"] == "completed" and res.ticks[i] == n
        assert np.array_equal(res.samples["reference"][i, :n], trace["reference"])
        assert np.array_equal(res.samples["noise_A"][i, :n], trace["noise_A"])
        for key, tol in (("deflection_self_um", 1e-9), ("deflection_actual_um", 1e-9),
                         ("controller_A", 1e-10), ("current_cmd_A", 1e-10)):
            assert np.max(np.abs(res.samples[key][i, :n] - trace[key])) <= tol, (i, key)


# -- cascade: per-point designs ----------------------------------------------------------

CASCADE_SHORT = {"duration_s": 8.0, "initial_s": 3.0, "noise_max_A": 0.01}


def _designs(tmp: Path, count: int) -> tuple[list[SensingModels], list[Path]]:
    """`count` calibrations of their own (the shipped one's hysteresis model with its
    density scaled and its grid shifted) and a cascade design for each (its own outer gain
    and hold band), saved as `vo2rig design` saves them."""
    models = load_sensing_models(LOADED)
    assert models is not None and models.actuation is not None
    cfg, dt = LOADED.rig.control, LOADED.rig.loop.period_s
    shipped = actuation_params(models)
    gains, _, _ = load_cascade(find_controller(cfg, "cascade", LOADED.controller_dirs()), cfg,
                               dt, hysteresis_fingerprint(shipped))
    out_models, dirs = [], []
    for i in range(count):
        act = replace(
            models.actuation, grid_start_C=models.actuation.grid_start_C + 0.3 * i,
            masses_um=tuple((1.0 + 0.03 * i) * v for v in models.actuation.masses_um))
        own = replace(models, actuation=act)
        params = actuation_params(own)
        sha = hysteresis_fingerprint(params)
        d = tmp / f"design-{i}"
        d.mkdir()
        save_cascade(d / "cascade.yaml",
                     replace(gains, outer_ki=gains.outer_ki * (1.0 - 0.1 * i),
                                         hold_band_um=0.05 * i),
                     params, {"hysteresis_sha256": sha,
                              "design_fingerprint": cascade_fingerprint(cfg, dt, sha)})
        out_models.append(own)
        dirs.append(d)
    return out_models, dirs


def test_the_same_cascade_draws_through_one_rig_and_64_give_the_same_records(
        tmp_path: Path) -> None:
    """64 points of a short noisy multisine, 4 calibrations with a design each (their own
    hysteresis models, outer gains, hold bands) x 16 noise seeds, through the batch engine
    at once (N = 64) and two of them alone (N = 1, designs 0 and 3): every kept trace, the
    outcome, the ticks and the metrics the same to the last bit. Each rig's law, rig, estimator and
    checks work elementwise; a point's metrics are sums over its own ticks in tick order."""
    models, dirs = _designs(tmp_path, 4)
    n = 64
    plants = [LOADED.rig.plant] * n
    seeds = list(range(1, n + 1))
    which = [i % 4 for i in range(n)]
    points = prepare_batch(LOADED, "multisine-noise", "cascade", plants, seeds=seeds,
                           program_seeds=seeds, overrides=CASCADE_SHORT,
                           models=[models[w] for w in which],
                           controllers_dirs=[dirs[w] for w in which])
    many = run_batch(LOADED.rig, points, keep=KEEPABLE)
    assert many.outcome == ["completed"] * n
    # the designs differ, so do the points (and not only by their noise)
    u = many.samples["controller_A"]
    assert not np.array_equal(u[0], u[4]) and not np.array_equal(u[1], u[5])
    for i in (0, 63):
        one = run_batch(LOADED.rig, prepare_batch(
            LOADED, "multisine-noise", "cascade", [plants[i]], seeds=[seeds[i]],
            program_seeds=[seeds[i]], overrides=CASCADE_SHORT, models=[models[which[i]]],
            controllers_dirs=[dirs[which[i]]]), keep=KEEPABLE)
        assert one.outcome[0] == many.outcome[i] and one.ticks[0] == many.ticks[i]
        for key in KEEPABLE:
            assert np.array_equal(one.samples[key][0], many.samples[key][i],
                                  equal_nan=True), (i, key)
        assert one.metrics[0] == many.metrics[i], i


@pytest.mark.slow
def test_batch_cascade_step_matches_the_scalar_loop(tmp_path: Path) -> None:
    """Two films through the batch engine and through `simulate` (its tolerances: 1e-9 um,
    1e-10 A). A tick's cascade takes discrete decisions (the inverse's bracket, the branch,
    the hold band) on the measured temperature, which the two simulated rigs compute in
    different orders (1e-13 C apart); on these points no decision differs."""
    plants = [LOADED.rig.plant, replace(
        LOADED.rig.plant, thermal=replace(
            LOADED.rig.plant.thermal, tau_s=22.0, heating_gain_C_per_A=46.0))]
    _check("step", "cascade", plants, [1, 2], SHORT_STEP, tmp_path)
