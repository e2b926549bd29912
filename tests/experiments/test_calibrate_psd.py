"""`vo2rig calibrate-psd` and the PSD calibration file the loop's conversion uses."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from vo2rig.cli.main import main
from vo2rig.clock import VirtualClock
from vo2rig.config.rig import load_config
from vo2rig.config.schema import ConfigError
from vo2rig.experiments.bench import Bench
from vo2rig.sensing.psd_calibration import load_psd_calibration

REPO = Path(__file__).resolve().parents[2]
FAST = ["--rate-C-per-s", "0.2", "--hold-s", "60", "--settle-s", "150", "--average-s", "10"]
GOOD = {"format": "vo2rig-psd-calibration", "format_version": 1, "rig_id": "r",
        "created": "2026-12-16T00:00:00+00:00", "recording": "x",
        "sensitivity_V_per_um": 0.142857, "offset_V": -1.0,
        "points": [{"temperature_C": 20.0, "deflection_um": 0.0, "psd_V": -1.0,
                    "psd_sd_V": 0.01, "samples": 80},
                   {"temperature_C": 85.0, "deflection_um": 70.0, "psd_V": 9.0,
                    "psd_sd_V": 0.01, "samples": 80}]}


def _config(tmp: Path, calibration_file: str | None = None) -> Path:
    data = yaml.safe_load((REPO / "config" / "rig.yaml").read_text())
    data["control"]["controllers_dir"] = str(REPO / "config" / "controllers")
    data["sensing"]["model_file"] = str(REPO / "config" / "models" / "self_sensing.yaml")
    if calibration_file:
        data["channels"]["psd"]["calibration_file"] = calibration_file
    (tmp / "experiments").symlink_to(REPO / "config" / "experiments")
    path = tmp / "rig.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize(("change", "where"), [
    (lambda d: d.update(extra=1), "extra: unknown key"),
    (lambda d: d.update(format_version=2), "format_version: expected 1"),
    (lambda d: d.update(sensitivity_V_per_um="x"), "sensitivity_V_per_um: expected a number"),
    (lambda d: d["points"].pop(), "points: expected at least 2"),
    (lambda d: d["points"][1].update(deflection_um=0.0), "points: expected two different"),
])
def test_calibration_file_is_strict(tmp_path: Path, change, where: str) -> None:
    data = json.loads(json.dumps(GOOD))
    change(data)
    p = tmp_path / "psd.yaml"
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as e:
        load_psd_calibration(p)
    assert str(e.value).startswith(f"{p}: ") and where in str(e.value), str(e.value)


@pytest.mark.slow
def test_recovers_the_simulated_psd_and_the_loop_uses_the_file(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = _config(tmp_path, "calibration/psd.yaml")
    assert main(["calibrate-psd", "--config", str(cfg), *FAST, "--json",
                 "--runs-dir", str(tmp_path / "runs")]) == 0
    out = json.loads(capsys.readouterr().out)
    print(out)
    # the simulated PSD: 0.111 V/um, -3.885 V at 0 um (0 um at 20 C, 70 um at 85 C)
    assert out["sensitivity_V_per_um"] == pytest.approx(0.111, rel=0.005)
    assert out["offset_V"] == pytest.approx(-3.885, abs=0.02)
    assert out["path"] == str(tmp_path / "calibration" / "psd.yaml") and out["hint"] is None
    cal = load_psd_calibration(out["path"])
    bench = Bench(load_config(cfg), VirtualClock(), runs_dir=str(tmp_path / "runs"))
    assert bench.channels.psd.sensitivity_V_per_um == cal.sensitivity_V_per_um
    assert bench.channels.psd.offset_V == cal.offset_V
    # the simulated rig's sensor keeps the config's numbers: the file changes the conversion
    assert bench.rig.channels.psd.sensitivity_V_per_um == 0.111


@pytest.mark.slow
def test_a_missing_calibration_file_is_one_message(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    cfg = _config(tmp_path, "calibration/none.yaml")
    assert main(["rig-check", "--config", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert "none.yaml" in err and "calibrate-psd" in err and "Traceback" not in err
