"""The smoke campaign end to end: --json summary, kill and resume, Dask, worker counts.

Every variant must give a byte-identical results.csv and summary.json to the reference run.
"""

from __future__ import annotations

import fcntl
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from vo2rig.campaign.runner import CampaignBusy, read_points, run_campaign
from vo2rig.campaign.spec import load_campaign
from vo2rig.config.schema import ConfigError

REPO = Path(__file__).resolve().parents[2]
SMOKE = REPO / "config" / "campaigns" / "robustness-smoke.yaml"
pytestmark = [pytest.mark.subprocess, pytest.mark.slow]


def _campaign(out: Path, *extra: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "vo2rig", "campaign", str(SMOKE), "--json",
                           "--out", str(out), *extra], capture_output=True, text=True,
                          timeout=900, cwd=REPO, check=check)


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:  # type: ignore[type-arg]
    out = tmp_path_factory.mktemp("campaign") / "ref"
    res = _campaign(out, "--workers", "2")
    return out, json.loads(res.stdout)


def _same(a: Path, b: Path) -> None:
    for name in ("results.csv", "summary.json", "summary.md", "results.schema.json"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


def test_smoke_json_prints_the_summary(reference) -> None:  # type: ignore[no-untyped-def]
    out, doc = reference
    campaign = load_campaign(SMOKE)
    n = len(campaign.points())
    assert doc["run"]["points_computed"] == n and doc["run"]["points_resumed"] == 0
    s = doc["summary"]
    assert s["points"] == n == s["points_expected"]
    for e in s["experiments"]:
        for c in e["controllers"]:
            assert c["points"] == campaign.spec.draws
            assert c["metrics"]["rmse_um"]["n"] + c["not_completed"] == campaign.spec.draws
            if c["controller"] != s["baseline"]:
                assert "vs_baseline" in c
    lines = (out / "results.csv").read_text().splitlines()
    assert len(lines) == n + 1
    header = lines[0].split(",")
    assert "p_tau_heating_s" in header and "rmse_um" in header and "outcome" in header
    assert (out / "summary.md").read_text().startswith("Campaign `robustness-smoke`")
    figures = sorted(p.name for p in (out / "figures").iterdir())
    assert "distribution-step.png" in figures and "rmse_um-vs-parameters-multisine.png" in figures
    assert len(list((out / "calibrations").glob("*.json"))) == campaign.spec.draws


def test_killed_and_restarted_computes_only_missing_points(reference, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    ref, _ = reference
    out = tmp_path / "killed"
    n = len(load_campaign(SMOKE).points())
    proc = subprocess.Popen([sys.executable, "-m", "vo2rig", "campaign", str(SMOKE), "--json",
                             "--out", str(out), "--workers", "2", "--no-figures"],
                            cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    deadline = time.monotonic() + 600
    try:
        while time.monotonic() < deadline:
            if len(read_points(out / "points.jsonl")) >= n // 2:
                break
            assert proc.poll() is None, "finished before it could be killed"
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the runner and its workers, at once
        proc.wait()
    before = read_points(out / "points.jsonl")
    assert n // 2 <= len(before) < n
    assert not (out / "results.csv").exists()
    res = _campaign(out, "--workers", "2")
    run = json.loads(res.stdout)["run"]
    assert run["points_resumed"] == len(before)
    assert run["points_computed"] == n - len(before)
    after = read_points(out / "points.jsonl")
    for pid, row in before.items():
        assert after[pid] == row
    _same(ref, out)


def test_dask_local_cluster_gives_identical_results(reference, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    distributed = pytest.importorskip("distributed")
    ref, _ = reference
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        res = _campaign(tmp_path / "dask", "--scheduler", cluster.scheduler_address,
                        "--no-figures")
    run = json.loads(res.stdout)["run"]
    assert run["scheduler"].startswith("tcp://") and run["workers"] == 2
    _same(ref, tmp_path / "dask")


def test_one_worker_gives_identical_results(reference, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    ref, _ = reference
    _campaign(tmp_path / "one", "--workers", "1", "--no-figures")
    _same(ref, tmp_path / "one")


def test_busy_and_foreign_directories_are_refused(reference, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    ref, _ = reference
    campaign = load_campaign(SMOKE)
    out = tmp_path / "busy"
    out.mkdir()
    fd = os.open(out / ".lock", os.O_CREAT | os.O_RDWR)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        with pytest.raises(CampaignBusy):
            run_campaign(campaign, out, workers=1)
    finally:
        os.close(fd)
    meta = json.loads((ref / "campaign.json").read_text())
    meta["depends"]["common"]["family"] = "0" * 64  # another family, or its file changed
    (out / "campaign.json").write_text(json.dumps(meta))
    with pytest.raises(ConfigError, match="holds another campaign.*family or its base rig"):
        run_campaign(campaign, out, workers=1)
    del meta["depends"]  # the former format: one fingerprint, which does not match
    (out / "campaign.json").write_text(json.dumps(meta))
    with pytest.raises(ConfigError, match="holds another campaign"):
        run_campaign(campaign, out, workers=1)
    bad = _campaign(tmp_path / "x", "--workers", "0", check=False)
    assert bad.returncode == 2 and bad.stderr.startswith("vo2rig: --workers")
    bad = _campaign(tmp_path / "x", "--scheduler", "http://x", check=False)
    assert bad.returncode == 2 and "--scheduler" in bad.stderr


def test_a_truncated_last_line_is_dropped(tmp_path: Path) -> None:
    p = tmp_path / "points.jsonl"
    p.write_text('{"point": "0:1:step:pid", "outcome": "completed"}\n{"point": "0:1:st')
    assert list(read_points(p)) == ["0:1:step:pid"]


def test_batch_engine_agrees_with_the_scalar_pipeline(reference, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    import csv

    ref, _ = reference
    text = SMOKE.read_text().replace("../families/", f"{SMOKE.parent.parent}/families/")
    spec = tmp_path / "robustness-smoke-batch.yaml"
    spec.write_text(text + "engine: batch\n")
    out = tmp_path / "batch"
    subprocess.run([sys.executable, "-m", "vo2rig", "campaign", str(spec), "--json", "--out",
                    str(out), "--workers", "2", "--no-figures"], capture_output=True,
                   text=True, timeout=900, cwd=REPO, check=True)
    a = list(csv.DictReader((ref / "results.csv").open()))
    b = list(csv.DictReader((out / "results.csv").open()))
    assert [r["point"] for r in a] == [r["point"] for r in b]
    for x, y in zip(a, b, strict=True):
        assert (x["outcome"], x["ticks"], x["fault_code"]) == (y["outcome"], y["ticks"],
                                                               y["fault_code"])
        for m in ("rmse_um", "max_error_um", "steady_state_error_um", "effort_sd_ma",
                  "self_sensing_rmse_um"):
            assert (x[m] == "") == (y[m] == ""), m
            if x[m]:
                # the scalar metrics come from the record's CSV, written to 4 decimals
                assert abs(float(x[m]) - float(y[m])) <= 1e-3, (x["point"], m)
