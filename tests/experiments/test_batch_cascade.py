"""`cascade` in the batch engine: per-point designs, N = 1 against N = 64, and `simulate`."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from vo2rig.control.store import (
    cascade_fingerprint,
    find_controller,
    hysteresis_fingerprint,
    load_cascade,
    save_cascade,
)
from vo2rig.experiments.batch import KEEPABLE, prepare_batch, run_batch
from vo2rig.experiments.bench import load_sensing_models
from vo2rig.experiments.controllers import actuation_params
from vo2rig.sensing.model_file import SensingModels

from test_batch_loop import LOADED, SHORT_STEP, _check

SHORT = {"duration_s": 8.0, "initial_s": 3.0, "noise_max_A": 0.01}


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
        act = dataclasses.replace(
            models.actuation, grid_start_C=models.actuation.grid_start_C + 0.3 * i,
            masses_um=tuple((1.0 + 0.03 * i) * v for v in models.actuation.masses_um))
        own = dataclasses.replace(models, actuation=act)
        params = actuation_params(own)
        sha = hysteresis_fingerprint(params)
        d = tmp / f"design-{i}"
        d.mkdir()
        save_cascade(d / "cascade.yaml",
                     dataclasses.replace(gains, outer_ki=gains.outer_ki * (1.0 - 0.1 * i),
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
    at once (N = 64) and two of them alone (N = 1): every kept trace, the outcome, the
    ticks and the metrics the same to the last bit. Each rig's law, rig, estimator and
    checks work elementwise; a point's metrics are sums over its own ticks in tick order."""
    models, dirs = _designs(tmp_path, 4)
    n = 64
    plants = [LOADED.rig.plant] * n
    seeds = list(range(1, n + 1))
    which = [i % 4 for i in range(n)]
    points = prepare_batch(LOADED, "multisine-noise", "cascade", plants, seeds=seeds,
                           program_seeds=seeds, overrides=SHORT,
                           models=[models[w] for w in which],
                           controllers_dirs=[dirs[w] for w in which])
    many = run_batch(LOADED.rig, points, keep=KEEPABLE)
    assert many.outcome == ["completed"] * n
    # the designs differ, so do the points (and not only by their noise)
    u = many.samples["controller_A"]
    assert not np.array_equal(u[0], u[4]) and not np.array_equal(u[1], u[5])
    for i in (0, 3, 62):
        one = run_batch(LOADED.rig, prepare_batch(
            LOADED, "multisine-noise", "cascade", [plants[i]], seeds=[seeds[i]],
            program_seeds=[seeds[i]], overrides=SHORT, models=[models[which[i]]],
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
    plants = [LOADED.rig.plant, dataclasses.replace(
        LOADED.rig.plant, thermal=dataclasses.replace(
            LOADED.rig.plant.thermal, tau_s=22.0, heating_gain_C_per_A=46.0))]
    _check("step", "cascade", plants, [1, 2], SHORT_STEP, tmp_path)
