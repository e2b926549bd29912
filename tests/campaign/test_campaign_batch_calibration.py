"""`engine: batch` calibrates the draws in batches: the same calibrations as the scalar engine.

A tiny campaign (3 design draws x pid x a shortened step, shortened calibration cycles) with
each engine. Design draw 1 cannot hold the standard 85 C peak: the batch gives it to the
scalar path, which lowers its peak.
"""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path
from typing import Any

import pytest

from vo2rig.campaign.points import METRICS, calibrate_draws
from vo2rig.campaign.runner import _calibration_task, read_calibrations, run_campaign
from vo2rig.campaign.spec import load_campaign

REPO = Path(__file__).resolve().parents[2]
FAMILY = REPO / "config" / "families" / "lab-spread.yaml"
# under load (this 2-core VM with 10 runnable jobs) the two campaigns took 13 min
pytestmark = [pytest.mark.slow, pytest.mark.timeout(2400)]

BODY = """\
family: {family}
seed_set: design
draws: 3
controllers: [pid]
experiments: [step]
overrides:
  step: {{hold_s: 10.0, initial_s: 40.0, settle_s: 3.0}}
calibration: {{rate_C_per_s: 0.3, hold_s: 10.0, settle_s: 20.0}}
engine: {engine}
batch_size: 2
"""


def _comparable(cal: dict[str, Any]) -> dict[str, Any]:
    """A calibration without what depends on the run, not the draw: CPU time, the model
    file's creation time."""
    out = {k: v for k, v in cal.items() if k != "cpu_s"}
    if out.get("model_text"):
        out["model_text"] = re.sub(r"\ncreated: [^\n]*", "", out["model_text"])
    return out


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("batchcal")
    outs = {}
    for engine in ("scalar", "batch"):
        spec = d / f"{engine}.yaml"
        spec.write_text(BODY.format(family=FAMILY, engine=engine))
        outs[engine] = d / engine
        stats = run_campaign(load_campaign(spec), outs[engine], workers=2, figures=False)
        assert stats.calibrations_computed == 3
    return outs


def test_batch_calibrations_equal_the_scalar_ones(runs: dict[str, Path]) -> None:
    scalar = read_calibrations(runs["scalar"] / "calibrations")
    batch = read_calibrations(runs["batch"] / "calibrations")
    assert sorted(scalar) == sorted(batch) == [0, 1, 2]
    for i in scalar:
        assert _comparable(batch[i]) == _comparable(scalar[i]), i
        assert batch[i]["ok"], batch[i]["error"]
        assert "recording: sweep-temperature-pid\n" in batch[i]["model_text"]
    assert scalar[1]["figures"]["peak_C"] < 85.0 == scalar[0]["figures"]["peak_C"]
    _same_table(runs["batch"], runs["scalar"])


def _same_table(batch: Path, scalar: Path) -> None:
    """results.csv of the two engines: the draws' parameters and calibration figures, the
    outcomes and ticks equal; the metrics to the scalar record's 4-decimal CSV (the points
    themselves run through the batch loops: `tests/campaign/test_campaign_run.py`)."""
    rows = {e: list(csv.DictReader((d / "results.csv").open()))
            for e, d in (("batch", batch), ("scalar", scalar))}
    assert len(rows["batch"]) == len(rows["scalar"]) == 3
    # the table says at which peak each draw was calibrated
    assert float(rows["scalar"][1]["cal_peak_C"]) < float(rows["scalar"][0]["cal_peak_C"]) == 85
    for b, s in zip(rows["batch"], rows["scalar"], strict=True):
        assert b.keys() == s.keys()
        for key in b:
            if key in METRICS:
                assert float(b[key]) == pytest.approx(float(s[key]), abs=1e-3), key
            else:
                assert b[key] == s[key], key


def test_the_weak_draw_goes_to_the_scalar_path(runs: dict[str, Path]) -> None:
    campaign = load_campaign(runs["batch"].parent / "batch.yaml")
    from vo2rig.campaign.points import CalibrationBatchTask

    res = calibrate_draws(CalibrationBatchTask((_calibration_task(campaign, 1),)))
    assert res["scalar_indices"] == [1]
    want = read_calibrations(runs["scalar"] / "calibrations")[1]
    assert _comparable(res["results"][0]) == _comparable(want)


def test_a_resumed_batch_campaign_recomputes_only_missing_calibrations(
        runs: dict[str, Path]) -> None:
    out = runs["batch"]
    (out / "calibrations" / "2.json").unlink()
    # as a kill before draw 2's batch came back: neither its calibration nor its points
    rows = (out / "points.jsonl").read_text().splitlines()
    (out / "points.jsonl").write_text("".join(f"{r}\n" for r in rows
                                              if not json.loads(r)["point"].startswith("2:")))
    before = {i: json.dumps(_comparable(c), sort_keys=True)
              for i, c in read_calibrations(out / "calibrations").items()}
    stats = run_campaign(load_campaign(out.parent / "batch.yaml"), out, workers=2,
                         figures=False)
    assert stats.calibrations_computed == 1 and stats.points_computed == 1
    after = read_calibrations(out / "calibrations")
    for i, text in before.items():
        assert json.dumps(_comparable(after[i]), sort_keys=True) == text
    _same_table(out, runs["scalar"])
