"""`cascade` in campaigns: designed once per draw from its calibration, resumable, extendable.

A tiny campaign (2 design draws x pid, cascade x a shortened step, calibrated on shortened
cycles with the reversal curves: `_campaign_helpers.CYCLES`) in-process; every variant must
give byte-identical tables to the reference run. Draw 1 of `design` cannot be calibrated
with the standard cycle (its stage clamps the current on the sweep), and these campaigns
keep to it (`adapt_peak: false`): its cascade point is `calibration-failed` without a
design.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from vo2rig.campaign.runner import read_calibrations, read_points, run_campaign
from vo2rig.campaign.spec import load_campaign
from vo2rig.config.schema import ConfigError

from _campaign_helpers import CYCLES_YAML, FAMILY, REPO

# under pytest-xdist the module's tests share one worker: the reference is computed once
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("campaign-cascade")]

BODY = """\
family: {family}
seed_set: design
draws: 2
controllers: {controllers}
experiments: [step]
overrides:
  step: {{hold_s: 10.0, initial_s: 40.0, settle_s: 3.0}}
calibration: {{adapt_peak: false, {cycles}}}
"""
TABLES = ("results.csv", "summary.json", "summary.md")


def _write(path: Path, controllers: str = "[pid, cascade]", extra: str = "") -> Path:
    path.write_text(_body(controllers) + extra)
    return path


def _body(controllers: str = "[pid, cascade]") -> str:
    return BODY.format(family=FAMILY, controllers=controllers, cycles=CYCLES_YAML)


def _same(a: Path, b: Path) -> None:
    for name in TABLES:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, dict]:  # type: ignore[type-arg]
    """pid alone first, then the same directory extended by cascade (the `extend` path)."""
    d = tmp_path_factory.mktemp("cascade")
    out = d / "ref"
    first = run_campaign(load_campaign(_write(d / "pid.yaml", "[pid]")), out, workers=2,
                         figures=False)
    assert first.points_computed == 2 and first.designs_computed == 0
    assert (out / "tmp").is_dir() and not list((out / "tmp").iterdir())
    spec = _write(d / "c.yaml", extra="baselines: [pid]\n")
    stats = run_campaign(load_campaign(spec), out, workers=2, figures=False)
    return out, spec, stats.as_dict()


def test_extending_controllers_computes_only_the_new_points(reference) -> None:  # type: ignore[no-untyped-def]
    out, spec, run = reference
    assert run["points_resumed"] == 2 and run["points_computed"] == 2
    assert run["calibrations_computed"] == 0 and run["designs_computed"] == 1
    rows = read_points(out / "points.jsonl")
    assert sorted(rows) == sorted(p.id for p in load_campaign(spec).points())
    designs = read_calibrations(out / "designs")
    assert sorted(designs) == [0]
    d = designs[0]
    assert d["ok"], d["error"]
    assert "format: vo2rig-controller/2" in d["controller_text"]
    assert d["figures"]["robust_stability_bound"] < 1.0
    for pid in ("0:1:step:pid", "0:1:step:cascade"):
        assert rows[pid]["outcome"] == "completed", (pid, rows[pid]["message"])
    assert rows["1:1:step:cascade"]["outcome"] == "calibration-failed"
    summary = json.loads((out / "summary.json").read_text())
    cascade = summary["experiments"][0]["controllers"][1]
    assert cascade["controller"] == "cascade"
    share = cascade["vs"]["pid"]["rmse_um"]
    assert share["n_draws"] == 1 and share["better_share_of_draws"] in (0.0, 1.0)
    header = (out / "results.csv").read_text().splitlines()[0].split(",")
    assert "design_robust_stability_bound" in header
    # nothing left in the campaign's temporary directory
    assert not list((out / "tmp").iterdir())


def test_one_worker_gives_identical_results(reference, tmp_path: Path,
                                           monkeypatch: pytest.MonkeyPatch) -> None:  # type: ignore[no-untyped-def]
    ref, spec, _ = reference
    monkeypatch.chdir(tmp_path)  # a relative --out: the model files' paths stay absolute
    stats = run_campaign(load_campaign(spec), Path("one"), workers=1, figures=False)
    assert stats.designs_computed == 1 and stats.calibrations_computed == 2
    _same(ref, tmp_path / "one")


def test_a_failed_design_is_a_row_not_a_crash(reference, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    ref, spec, _ = reference
    out = tmp_path / "nodesign"
    (out / "calibrations").mkdir(parents=True)
    for f in (ref / "calibrations").iterdir():
        cal = json.loads(f.read_text())
        if cal["ok"]:  # a calibration without the reversal curves' hysteresis model
            text = cal["model_text"]
            cal["model_text"] = text[:text.index("\nactuation:")] + "\n"
        (out / "calibrations" / f.name).write_text(json.dumps(cal))
    stats = run_campaign(load_campaign(spec), out, workers=1, figures=False)
    assert stats.designs_computed == 1
    row = read_points(out / "points.jsonl")["0:1:step:cascade"]
    assert row["outcome"] == "design-failed"
    assert "no deflection-temperature hysteresis model" in row["message"]
    assert read_points(out / "points.jsonl")["0:1:step:pid"]["outcome"] == "completed"


def test_a_finished_campaign_redoes_nothing(reference) -> None:  # type: ignore[no-untyped-def]
    out, spec, _ = reference
    before = (out / "designs" / "0.json").read_bytes()
    stats = run_campaign(load_campaign(spec), out, workers=1, figures=False)
    assert (stats.points_computed, stats.calibrations_computed, stats.designs_computed) == (
        0, 0, 0)
    assert (out / "designs" / "0.json").read_bytes() == before


def test_a_changed_dependency_is_refused(reference, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    out, _, _ = reference
    changed = tmp_path / "c.yaml"
    changed.write_text(_body().replace("hold_s: 10.0", "hold_s: 11.0"))
    with pytest.raises(ConfigError, match=r"changed experiment step \(file, overrides\)"):
        run_campaign(load_campaign(changed), out, workers=1, figures=False)
    other = tmp_path / "o.yaml"
    assert "rate_C_per_s: 0.5," in _body()
    other.write_text(_body().replace("rate_C_per_s: 0.5,", "rate_C_per_s: 0.3,"))
    with pytest.raises(ConfigError, match="changed calibration settings"):
        run_campaign(load_campaign(other), out, workers=1, figures=False)


def test_batch_engine_runs_cascade_in_batches_with_each_draw_s_design(
        reference, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """`engine: batch`, after the design task: the cascade point runs in the batch engine
    (`run_batch_points`, with the draw's own controller file) and agrees with the scalar
    engine's row; a directory whose cascade points ran scalar keeps them scalar."""
    import csv

    from _campaign_helpers import InlinePool

    ref, spec, _ = reference
    batch = tmp_path / "b.yaml"
    batch.write_text(spec.read_text() + "engine: batch\n")
    out = tmp_path / "batch"
    # the reference's calibrations and designs, so only the points run
    out.mkdir()
    for sub in ("calibrations", "designs"):
        (out / sub).mkdir()
        for f in (ref / sub).iterdir():
            (out / sub / f.name).write_bytes(f.read_bytes())
    pool = InlinePool(slots=1)
    run_campaign(load_campaign(batch), out, pool=pool, figures=False)
    tasks = [task for name, task, _ in pool.calls if name == "run_batch_points"]
    cascade = [t for t in tasks if t.controller == "cascade"]
    assert [name for name, _, _ in pool.calls if name == "run_point"] == []
    assert len(cascade) == 1 and cascade[0].indices == (0,)
    assert cascade[0].controller_texts == (
        read_calibrations(ref / "designs")[0]["controller_text"],)
    assert json.loads((out / "campaign.json").read_text())["depends"]["controllers"][
        "cascade"]["engine"] == "batch"
    a = {r["point"]: r for r in csv.DictReader((ref / "results.csv").open())}
    b = {r["point"]: r for r in csv.DictReader((out / "results.csv").open())}
    assert a.keys() == b.keys()
    for pid in a:
        assert (a[pid]["outcome"], a[pid]["ticks"]) == (b[pid]["outcome"], b[pid]["ticks"])
        for m in ("rmse_um", "max_error_um", "steady_state_error_um", "effort_sd_ma"):
            if a[pid][m]:  # the scalar metrics come from the record's CSV (4 decimals)
                assert abs(float(a[pid][m]) - float(b[pid][m])) <= 1e-3, (pid, m)
    # a directory of `engine: batch` whose cascade points ran scalar (before its batch
    # form): they stay scalar (its depends keep the engine), the very same rows
    again = tmp_path / "again"
    shutil.copytree(out, again)
    meta = json.loads((again / "campaign.json").read_text())
    meta["depends"]["controllers"]["cascade"]["engine"] = "scalar"
    (again / "campaign.json").write_text(json.dumps(meta))
    (again / "points.jsonl").write_text("".join(
        line + "\n" for line in (out / "points.jsonl").read_text().splitlines()
        if ":cascade" not in line))
    pool = InlinePool(slots=1)
    run_campaign(load_campaign(batch), again, pool=pool, figures=False)
    assert [task.controller for name, task, _ in pool.calls if name == "run_point"] == [
        "cascade"]
    c = {r["point"]: r for r in csv.DictReader((again / "results.csv").open())}
    assert c["0:1:step:cascade"] == a["0:1:step:cascade"]
    assert json.loads((again / "campaign.json").read_text())["depends"]["controllers"][
        "cascade"]["engine"] == "scalar"


@pytest.mark.subprocess
def test_killed_and_restarted_gives_identical_results_and_no_tmp_leftovers(
        reference, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    ref, spec, _ = reference
    out = tmp_path / "killed"
    # the reference's calibrations: killed among the design and the points (a fresh run of
    # calibrations, design and points: test_one_worker_gives_identical_results)
    shutil.copytree(ref / "calibrations", out / "calibrations")
    systmp = tmp_path / "systmp"
    systmp.mkdir()
    env = {**os.environ, "TMPDIR": str(systmp)}
    cmd = [sys.executable, "-m", "vo2rig", "campaign", str(spec), "--json", "--out", str(out),
           "--workers", "2", "--no-figures"]
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True, env=env)
    deadline = time.monotonic() + 600
    try:
        # killed once the design is saved, while the cascade point runs in its directory
        while time.monotonic() < deadline:
            if ((out / "designs" / "0.json").exists() and (out / "tmp").exists()
                    and list((out / "tmp").glob("vo2rig-point-*"))):
                break
            assert proc.poll() is None, "finished before it could be killed"
            time.sleep(0.01)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert not (out / "results.csv").exists()
    assert list((out / "tmp").iterdir()), "the killed tasks' directories are under OUT/tmp"
    assert not [p for p in systmp.iterdir() if p.name.startswith("vo2rig-")]
    res = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=900,
                         check=True, env=env)
    run = json.loads(res.stdout)["run"]
    assert (run["designs_computed"], run["calibrations_computed"]) == (0, 0)
    assert run["points_computed"] >= 1
    assert not list((out / "tmp").iterdir())  # the leftovers are removed
    _same(ref, out)
