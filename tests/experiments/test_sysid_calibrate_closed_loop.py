"""System identification, the calibration cycle end to end, and each controller on the rig."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vo2rig.config.rig import load_config
from vo2rig.experiments.calibrate import calibrate
from vo2rig.experiments.simulate import simulate
from vo2rig.experiments.sysid import fit_step, fit_steps
from vo2rig.recording import load_run
from vo2rig.sensing.model_file import load_models

REPO = Path(__file__).resolve().parents[2]
LOADED = load_config(REPO / "config" / "rig.yaml")


def _fopdt(t: np.ndarray, gain: float, tau: float, dead: float, current: float) -> np.ndarray:
    s = np.clip(t - dead, 0.0, None)
    return 25.0 + gain * current * (1.0 - np.exp(-s / tau))


def test_fit_step_recovers_gain_tau_and_dead_time() -> None:
    t = np.arange(0, 300, 0.01)
    f = fit_step(t, _fopdt(t, -50.0, 25.0, 0.375, -0.4), -0.4)
    assert f.gain_C_per_A == pytest.approx(-50.0, rel=1e-3)
    assert f.tau_s == pytest.approx(25.0, rel=1e-3)
    assert f.dead_time_s == pytest.approx(0.375, abs=0.01)


def test_fit_steps_finds_each_step_in_a_recording() -> None:
    t = np.arange(0, 800, 0.125)
    current = np.where((t >= 100) & (t < 400), -0.3, 0.0) + np.where(t >= 500, -0.6, 0.0)
    temp = np.full_like(t, 25.0)
    for t0, t1, i in ((100, 400, -0.3), (500, 800, -0.6)):
        m = (t >= t0) & (t < t1)
        temp[m] = _fopdt(t[m] - t0, -50.0, 25.0, 0.375, i)
    fits = fit_steps(t, current, temp)
    assert [f.current_A for f in fits] == [-0.3, -0.6]
    assert all(abs(f.tau_s - 25.0) < 0.5 and abs(f.gain_C_per_A + 50) < 0.5 for f in fits)


@pytest.mark.slow
def test_sysid_experiment_reports_table1_fits(tmp_path: Path) -> None:
    s = simulate(LOADED, "sysid", overrides={"hold_s": 200.0, "rest_s": 150.0},
                 runs_dir=str(tmp_path)).summary()
    assert [round(f["current_A"], 2) for f in s["sysid"]] == [-0.2, -0.4, -0.6, -0.8]
    for f in s["sysid"]:
        assert f["tau_s"] == pytest.approx(25.0, abs=1.0)
    paper = {-0.2: 39.7, -0.4: 49.2, -0.6: 59.1, -0.8: 70.1}
    for f in s["sysid"]:
        assert f["steady_C"] == pytest.approx(paper[round(f["current_A"], 1)], abs=1.5)


@pytest.mark.slow
def test_calibration_end_to_end_meets_the_error_figures(tmp_path: Path) -> None:
    cal = calibrate(LOADED, out=str(tmp_path / "model.yaml"), runs_dir=str(tmp_path / "runs"),
                    overrides={"rate_C_per_s": 0.2, "hold_s": 20.0, "settle_s": 60.0})
    s = cal.result.summary()
    assert s["degree"] == 9 and s["input"] == "log10_R"
    assert s["mid_range_max_error_um"] < 2.5
    assert s["hysteresis_model_max_error_um"] <= 0.5 * s["max_error_um"]
    assert (s["hysteresis_model_minor_loop_max_error_um"]
            <= 0.5 * s["polynomial_minor_loop_max_error_um"])
    assert s["input_comparison_max_error_um"]["log10_R"] < s["input_comparison_max_error_um"]["R"]
    models = load_models(cal.model_path)
    assert models.recording == cal.major_run.name and models.rig_id == "sim-rig"
    # the deflection-temperature model: fitted on the major loop and the reversal curves,
    # validated on the minor loops it never saw
    assert cal.forc_run is not None and models.actuation is not None and cal.actuation
    assert cal.actuation["validation_max_error_um"] < 1.5
    assert cal.actuation["validation_rms_error_um"] < 0.3
    assert models.actuation.statistics.validation_max_error_um == pytest.approx(
        cal.actuation["validation_max_error_um"])
    major = load_run(cal.major_run)
    assert major.meta["outcome"] == "completed" and major.meta["mode"] == "temperature"
    err = major["reference"] - major["temperature_C"]
    assert np.nanmax(np.abs(err[len(err) // 10:])) < 2.0  # the PID tracks the program


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["pid", "hinf-paper", "hinf", "hinf-integral", "cascade"])
def test_each_controller_tracks_a_constant_reference_on_the_sim_rig(tmp_path: Path,
                                                                     controller: str) -> None:
    s = simulate(LOADED, "step", controller, runs_dir=str(tmp_path),
                 overrides={"setpoints_um": [35.0], "hold_s": 150.0, "initial_s": 0.0,
                            "settle_s": 20.0}).summary()
    assert s["outcome"] == "completed"
    run = load_run(s["run_dir"])
    tail = run["t_s"] >= run["t_s"][-1] - 20.0
    e_self = 35.0 - run["deflection_self_um"][tail]
    assert abs(e_self.mean()) < 1.0  # feedforward + law hold the operating point
    assert np.all(np.abs(run["current_cmd_A"]) <= 1.2 + 1e-12)
