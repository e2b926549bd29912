"""The daemon on config/rig-serial.yaml (rig `bench-rig`) and the shipped simulator model.

The model file carries the rig id it was calibrated on (`sim-rig`); the daemon on another rig
runs without self-sensing and refuses deflection experiments, naming how to calibrate, until
the rig has its own model or the config accepts that one explicitly.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import yaml

from _hil_helpers import REPO, emulator, serial_config

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "daemon"))
from _daemon_helpers import running_daemon

pytestmark = [pytest.mark.hil, pytest.mark.wallclock, pytest.mark.subprocess]

STEP = ["--controller", "pid", "--set", "setpoints_um=[12.0]", "--set", "hold_s=2",
        "--set", "settle_s=1", "--set", "initial_s=1"]


def _set(cfg: Path, **sensing: str) -> None:
    data = yaml.safe_load(cfg.read_text())
    data["sensing"].update(sensing)
    cfg.write_text(yaml.safe_dump(data))


def test_daemon_refuses_the_simulator_model_until_calibrated_or_accepted(
        tmp_path: Path) -> None:
    cfg = serial_config(tmp_path, tmp_path / "board", accept_sim_model=False)
    with emulator(tmp_path, cfg), running_daemon(tmp_path, cfg) as d:
        r = d.cli("start", "step", *STEP)
        assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
        line = r.stderr.strip()
        print(line)
        assert line.count("\n") == 0 and "Traceback" not in line
        assert "made on rig 'sim-rig', this config is rig 'bench-rig'" in line
        assert "vo2rig calibrate" in line and "sensing.accept_model_rig_id: sim-rig" in line
        assert d.status()["state"] == "idle"
        # temperature and current programs need no model: the calibration can run
        r = d.cli("start", "sysid", "--set", "currents_A=[-0.1]", "--set", "hold_s=1",
                  "--set", "rest_s=1")
        assert r.returncode == 0, r.stderr
        d.wait_state("idle", 30)
        events = [e for e in d.log_events() if e.get("event") == "model_refused"]
        assert events and "sim-rig" in events[0]["reason"]
    # the config accepts the simulator's model explicitly
    _set(cfg, accept_model_rig_id="sim-rig")
    with emulator(tmp_path, cfg), running_daemon(tmp_path, cfg) as d:
        r = d.cli("start", "step", *STEP)
        assert r.returncode == 0, r.stderr
        d.wait_state("idle", 30)
    # a model calibrated on this rig (same file, as if `vo2rig calibrate` had written it here)
    data = yaml.safe_load((REPO / "config" / "models" / "self_sensing.yaml").read_text())
    data["rig_id"] = "bench-rig"
    own = tmp_path / "etc" / "own-model.yaml"
    own.write_text(yaml.safe_dump(data))
    _set(cfg, model_file=str(own))
    data = yaml.safe_load(cfg.read_text())
    del data["sensing"]["accept_model_rig_id"]
    cfg.write_text(yaml.safe_dump(data))
    with emulator(tmp_path, cfg), running_daemon(tmp_path, cfg) as d:
        r = d.cli("start", "step", *STEP)
        assert r.returncode == 0, r.stderr
        d.wait_state("idle", 30)
