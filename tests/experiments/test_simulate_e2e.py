"""Experiments end to end on the simulated rig, through the same loop as the daemon."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from vo2rig.config.rig import load_config
from vo2rig.experiments.reproduce import (
    CONTROLLERS,
    EXPERIMENTS,
    EXTRA_CONTROLLERS,
    EXTRA_DELTAS,
    QUICK,
    reproduce,
)
from vo2rig.experiments.simulate import simulate
from vo2rig.recording import load_run

REPO = Path(__file__).resolve().parents[2]
LOADED = load_config(REPO / "config" / "rig.yaml")
SHORT_STEP = {"hold_s": 5.0, "initial_s": 20.0, "settle_s": 2.0}


@pytest.mark.slow
def test_short_step_end_to_end(tmp_path: Path) -> None:
    res = simulate(LOADED, "step", "pid", seed=3, overrides=SHORT_STEP, runs_dir=str(tmp_path))
    s = res.summary()
    assert s["outcome"] == "completed" and s["ticks"] == int(35 / 0.125)
    run = load_run(s["run_dir"])
    assert len(run) == s["ticks"]
    meta = run.meta
    assert meta["outcome"] == "completed" and meta["experiment"]["params"]["hold_s"] == 5.0
    assert len(meta["config"]["sha256"]) == 64
    assert meta["controller"]["name"] == "pid" and meta["self_sensing"]["model"] == "preisach"
    assert set(meta["versions"]) >= {"vo2rig", "numpy", "scipy", "control"}
    assert meta["seed"] == {"program": 3, "sim": 3}
    m = run.metrics
    for key in ("rmse_um", "max_error_um", "steady_state_error_um", "effort_sd_ma",
                "self_sensing_rmse_um"):
        assert m[key] is not None and m[key] >= 0
    assert m["self_sensing_rmse_um"] < 1.0


@pytest.mark.slow
def test_same_seed_same_run(tmp_path: Path) -> None:
    a = simulate(LOADED, "step", "hinf-paper", seed=5, overrides=SHORT_STEP,
                 runs_dir=str(tmp_path)).summary()
    b = simulate(LOADED, "step", "hinf-paper", seed=5, overrides=SHORT_STEP,
                 runs_dir=str(tmp_path)).summary()
    assert a["metrics"] == b["metrics"] and a["run_dir"] != b["run_dir"]


@pytest.mark.parametrize(("experiment", "overrides"), [
    ("multisine-noise", {"duration_s": 30.0, "initial_s": 5.0}),
    ("sweep", {"rate_C_per_s": 1.0, "hold_s": 5.0, "settle_s": 10.0}),
    ("sysid", {"hold_s": 60.0, "rest_s": 60.0}),
])
@pytest.mark.slow
def test_every_experiment_kind_simulates(tmp_path: Path, experiment: str,
                                         overrides: dict) -> None:
    s = simulate(LOADED, experiment, None, overrides=overrides,
                 runs_dir=str(tmp_path)).summary()
    assert s["outcome"] == "completed", s
    run = load_run(s["run_dir"])
    assert len(run) == s["ticks"] > 0 and run.meta["outcome"] == "completed"
    if experiment == "multisine-noise":
        noise = run["noise_A"]
        assert 0 < abs(noise).max() <= 0.01
    if experiment == "sysid":
        assert set(run["reference"].round(3)) >= {0.0, -0.2, -0.8}


@pytest.mark.subprocess
def test_simulate_cli_json_and_errors(tmp_path: Path) -> None:
    env = {"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"}
    ok = subprocess.run([sys.executable, "-m", "vo2rig", "simulate", "step", "--json",
                         "--controller", "hinf", "--out", str(tmp_path), "--set", "hold_s=3",
                         "--set", "initial_s=5", "--set", "settle_s=1", "--delta", "1"],
                        capture_output=True, text=True, env=env, cwd=REPO, timeout=120)
    assert ok.returncode == 0, ok.stderr
    s = json.loads(ok.stdout)
    assert set(s) >= {"experiment", "controller", "seed", "delta", "ticks", "duration_s",
                      "outcome", "run_dir", "metrics"}
    assert s["delta"] == 1.0
    bad = subprocess.run([sys.executable, "-m", "vo2rig", "simulate", "step", "--controller",
                          "temperature-pid", "--out", str(tmp_path)],
                         capture_output=True, text=True, env=env, cwd=REPO, timeout=60)
    assert bad.returncode == 5 and "Traceback" not in bad.stderr
    delta = subprocess.run([sys.executable, "-m", "vo2rig", "simulate", "step", "--delta", "3"],
                           capture_output=True, text=True, env=env, cwd=REPO, timeout=60)
    assert delta.returncode == 2 and "--delta" in delta.stderr


@pytest.mark.slow
def test_reproduce_quick(tmp_path: Path) -> None:
    # in two worker processes: the rows in the serial order, each the run a serial
    # `simulate` gives (checked on the first and the last)
    result = reproduce(LOADED, tmp_path, quick=True, feedforward_off_too=False,
                       reference_yaml=REPO / "config" / "paper-results.yaml", workers=2)
    rows = result["rows"]
    assert [(r["experiment"], r["controller"], r.get("delta")) for r in rows] == [
        (e, c, None) for e in EXPERIMENTS for c in CONTROLLERS] + [
        (e, c, d) for e in EXPERIMENTS for c in EXTRA_CONTROLLERS for d in EXTRA_DELTAS]
    first, last = rows[0], rows[-1]
    serial = [simulate(LOADED, first["experiment"], first["controller"], seed=1,
                       runs_dir=str(tmp_path / "serial"), overrides=QUICK[first["experiment"]]),
              simulate(LOADED, last["experiment"], last["controller"], seed=1,
                       delta=last["delta"], runs_dir=str(tmp_path / "serial"),
                       overrides=QUICK[last["experiment"]])]
    for row, run in zip((first, last), serial, strict=True):
        s = run.summary()
        assert row["ticks"] == s["ticks"] and row["rmse_um"] == s["metrics"]["rmse_um"]
        assert row["max_error_um"] == s["metrics"]["max_error_um"]
    assert {(r["experiment"], r["controller"]) for r in rows if "delta" not in r} == {
        (e, c) for e in EXPERIMENTS for c in CONTROLLERS}
    # the controllers beyond the paper, at each delta, beside them
    assert {(r["experiment"], r["controller"], r["delta"]) for r in rows if "delta" in r} == {
        (e, c, d) for e in EXPERIMENTS for c in EXTRA_CONTROLLERS for d in EXTRA_DELTAS}
    assert all(r["overshoot_um"] is not None for r in rows
               if "delta" in r and r["experiment"] == "step")
    assert "overshoot_um" not in rows[0]  # the paper's rows keep their keys
    for r in rows:
        assert r["outcome"] == "completed"
        assert r["rmse_um"] is not None and r["max_error_um"] is not None
        assert load_run(r["run_dir"]).meta["outcome"] == "completed"
    assert result["paper"]["step"]["PID"]["rmse_um"] == 6.28
    assert len(result["improvement_vs_pid_percent"]) == 9


def test_reproduce_refuses_a_worker_count_out_of_range(capsys: pytest.CaptureFixture[str],
                                                       tmp_path: Path) -> None:
    from vo2rig.cli.main import main

    assert main(["reproduce", "--workers", "0", "--out", str(tmp_path / "x")]) == 2
    assert capsys.readouterr().err.strip() == "vo2rig: --workers: expected 1 .. 1024, got 0"
    assert not (tmp_path / "x").exists()
