"""The calibration's temperature sweeps on the batch rig against the scalar `calibrate`."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vo2rig.campaign.spec import load_campaign
from vo2rig.clock import VirtualClock
from vo2rig.config.rig import LoadedConfig, load_config
from vo2rig.control.feedforward import PeltierMap
from vo2rig.control.temperature import TemperatureLaw
from vo2rig.experiments.batch_calibrate import (
    KEPT,
    BatchSweepBench,
    _BatchTemperature,
    calibrate_batch,
    csv_rounded,
    cycle_programs,
)
from vo2rig.experiments.bench import Bench
from vo2rig.experiments.calibrate import calibrate, record_cycle
from vo2rig.experiments.program_check import ProgramCheck, ProgramNotFollowed
from vo2rig.loop.cycle import RUNNING, TickRecord
from vo2rig.recording import RunWriter, load_run

from _hypothesis_budget import examples

REPO = Path(__file__).resolve().parents[2]
LOADED = load_config(REPO / "config" / "rig.yaml")
SMOKE = REPO / "config" / "campaigns" / "robustness-smoke.yaml"
# shortened cycles that lab-spread stages still follow (the campaign's are 0.2 C/s, 20 s, 30 s)
SHORT = {"rate_C_per_s": 0.3, "hold_s": 10.0, "settle_s": 20.0}
CYCLES = ("sweep", "sweep-minor", "sweep-forc")


def _law() -> TemperatureLaw:
    rig = LOADED.rig
    return TemperatureLaw(rig.temperature_control, PeltierMap(rig.control.feedforward.peltier),
                          rig.loop.period_s)


@settings(max_examples=examples(25), deadline=None)
@given(st.lists(st.tuples(st.floats(15.0, 95.0), st.floats(15.0, 95.0),
                          st.floats(-1.5, 1.5)), min_size=1, max_size=40),
       st.floats(-1.0, 1.0))
def test_batch_temperature_law_steps_as_the_scalar_law(
        ticks: list[tuple[float, float, float]], u0: float) -> None:
    scalar = _law()
    batch = _BatchTemperature([_law(), _law()])
    scalar.reset(u0)
    batch.reset(np.array([u0, u0]))
    for ref, temp, applied in ticks:
        e = ref - temp
        u = scalar.step(e, temp)
        ub = batch.step(np.array([e, e]), np.array([temp, temp]))
        assert ub[0] == ub[1] == u  # bit for bit
        scalar.applied(applied)
        batch.applied(np.array([applied, applied]))


@settings(max_examples=examples(20), deadline=None)
@given(st.lists(st.floats(-1e5, 1e6, allow_nan=False), min_size=1, max_size=20))
def test_csv_rounded_is_what_a_record_reads_back(values: list[float]) -> None:
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        writer = RunWriter(Path(tmp) / "run", background_sync=False)
        rec = TickRecord()
        for v in values:
            for col in KEPT:
                setattr(rec, col, v)
            rec.t_s = v
            writer.record(rec)
        writer.close()
        writer.release()
        data = load_run(Path(tmp) / "run")
    for col in KEPT:
        got = csv_rounded(np.array(values) - (values[0] if col == "t_s" else 0.0), col)
        assert np.array_equal(got, data[col]), col


def _draws(indices: list[int]) -> tuple[LoadedConfig, list[LoadedConfig]]:
    campaign = load_campaign(SMOKE)
    fam = campaign.family
    loadeds = []
    for i in indices:
        lo = fam.loaded(fam.draw(campaign.seed, i))
        rig = dataclasses.replace(lo.rig, plant=dataclasses.replace(lo.rig.plant, seed=1))
        loadeds.append(dataclasses.replace(lo, rig=rig))
    return fam.base, loadeds


def _scalar_cycles(loaded: LoadedConfig, overrides: dict[str, Any],
                   tmp: Path) -> dict[str, dict[str, np.ndarray]]:
    """The three cycles on one bench as `calibrate` records them, at full precision."""
    bench = Bench(loaded, VirtualClock(), runs_dir=str(tmp), self_sensing=False)
    rows: list[dict[str, float]] = []

    def capture(rec: TickRecord) -> None:
        if rec.state == RUNNING:
            rows.append({c: getattr(rec, c) for c in KEPT})

    bench.cycle.listeners.append(capture)
    out = {}
    bench.open()
    try:
        for name in CYCLES:
            rows.clear()
            record_cycle(bench, name, overrides)
            t0 = rows[0]["t_s"]
            out[name] = {c: np.array([r[c] - (t0 if c == "t_s" else 0.0) for r in rows])
                         for c in KEPT}
    finally:
        bench.close()
    return out


@pytest.mark.slow
def test_batch_sweeps_equal_the_scalar_calibration_cycles(tmp_path: Path) -> None:
    base, loadeds = _draws([0, 1, 2])
    progs = cycle_programs(base, SHORT, base.rig.loop.period_s)
    law = _law()
    bench = BatchSweepBench(base.rig, [lo.rig.plant for lo in loadeds])
    runs = {name: bench.run(name, [progs[name]] * 3, [law] * 3) for name in CYCLES}
    worst: dict[str, float] = {}
    for i, lo in enumerate(loadeds):
        scalar = _scalar_cycles(lo, SHORT, tmp_path / str(i))
        for name in CYCLES:
            assert runs[name].completed[i]
            for col in KEPT:
                got, want = runs[name].samples[col][i], scalar[name][col]
                assert got.shape == want.shape, (i, name, col)
                err = float(np.max(np.abs(got - want)))
                worst[col] = max(worst.get(col, 0.0), err)
    # the closed-form thermal update against the scalar rig's step by step: rounding only
    assert worst["temperature_C"] <= 1e-9 and worst["deflection_actual_um"] <= 1e-9
    assert worst["current_cmd_A"] <= 1e-10 and worst["controller_A"] <= 1e-10
    assert worst["resistance_ohm"] <= 1e-9 * 1e6  # relative 1e-9 on up to 1 Mohm
    assert worst["t_s"] == worst["reference"] == 0.0


def _strip_created(text: str) -> str:
    return re.sub(r"\ncreated: [^\n]*", "", text)


@pytest.mark.slow
def test_batch_calibration_writes_the_scalar_model_files(tmp_path: Path) -> None:
    # design draw 1 cannot hold the 85 C peak: the batch gives its major loop's checks back
    base, loadeds = _draws([0, 1])
    outs = [str(tmp_path / f"batch-{i}.yaml") for i in range(2)]
    res = calibrate_batch(base, [lo.rig.plant for lo in loadeds], outs, overrides=SHORT,
                          recording_id="sweep-temperature-pid")
    scalar = calibrate(loadeds[0], out=str(tmp_path / "scalar-0.yaml"),
                       runs_dir=str(tmp_path / "runs"), overrides=SHORT,
                       recording_id="sweep-temperature-pid")
    assert res[0].calibration is not None
    assert _strip_created(Path(outs[0]).read_text()) == _strip_created(
        scalar.model_path.read_text())
    assert res[0].calibration.result.summary() == scalar.result.summary()
    assert res[0].calibration.checks[0].as_dict() | {"run": ""} == \
        scalar.checks[0].as_dict() | {"run": ""}
    assert res[1].calibration is None and res[1].reason == "program"
    with pytest.raises(ProgramNotFollowed) as failed:
        calibrate(loadeds[1], out=str(tmp_path / "scalar-1.yaml"),
                  runs_dir=str(tmp_path / "runs"), overrides=SHORT)
    want = failed.value.checks[0]
    got = res[1].checks[0]
    assert got.suggested_peak_C == want.suggested_peak_C is not None
    assert dataclasses.replace(got, run="") == dataclasses.replace(want, run="")
    assert not Path(outs[1]).exists()


def _failure(suggested: float | None) -> ProgramNotFollowed:
    return ProgramNotFollowed([ProgramCheck("x", 85.0, 80.0, 40.0, 0.0, 1.2,
                                            ("the 85 C peak was not reached",), suggested)])


def test_adapting_peak_goes_on_from_a_failure_the_caller_already_had(
        monkeypatch: pytest.MonkeyPatch) -> None:
    from vo2rig.experiments import calibrate as cal

    peaks: list[float | None] = []

    def fake(loaded: Any, **kwargs: Any) -> Any:
        peaks.append(kwargs.get("peak_C"))
        if len(peaks) < 2:
            raise _failure(78.0)
        return "calibrated"

    monkeypatch.setattr(cal, "calibrate", fake)
    assert cal.calibrate_adapting_peak(LOADED, failed=_failure(80.0)) == "calibrated"
    assert peaks == [80.0, 78.0]  # the standard peak is not tried again
    given = _failure(None)
    with pytest.raises(ProgramNotFollowed) as exc:
        cal.calibrate_adapting_peak(LOADED, failed=given)
    assert exc.value is given
    # PEAK_ATTEMPTS in all, the caller's one counted
    peaks.clear()

    def always_fails(loaded: Any, **kwargs: Any) -> Any:
        peaks.append(kwargs.get("peak_C"))
        raise _failure(75.0)

    monkeypatch.setattr(cal, "calibrate", always_fails)
    with pytest.raises(ProgramNotFollowed):
        cal.calibrate_adapting_peak(LOADED, failed=_failure(80.0))
    assert len(peaks) == cal.PEAK_ATTEMPTS - 1
