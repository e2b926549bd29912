"""`vo2rig calibrate --daemon`: the calibration's major loop as an experiment the daemon runs
(the port stays the daemon's), checked and fitted from its record by the client."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from _daemon_helpers import cli, make_config, running_daemon

pytestmark = [pytest.mark.wallclock, pytest.mark.subprocess]


def test_calibrate_through_the_daemon_checks_the_program(tmp_path: Path) -> None:
    cfg = make_config(tmp_path)
    model = tmp_path / "model.yaml"
    with running_daemon(tmp_path, cfg) as d:
        # a ramp at 5 C/s, which the stage (tau 25 s) cannot follow: 85 C is not reached
        r = cli("calibrate", "--daemon", "--config", str(cfg), "--socket", str(d.socket),
                "--out", str(model), "--set", "rate_C_per_s=5", "--set", "hold_s=0",
                "--set", "settle_s=0", "--set", "start_C=25", timeout=120)
        print(r.stderr)
        assert r.returncode == 1, (r.returncode, r.stdout, r.stderr)
        assert "calibration cycle started on the daemon" in r.stderr
        assert "the 85 C peak was not reached" in r.stderr and "no model was written" in (
            r.stderr)
        assert not model.exists()
        runs = [p for p in d.runs.iterdir() if "calibrate" in p.name]
        assert len(runs) == 1
        meta = json.loads((runs[0] / "meta.json").read_text())
        assert meta["experiment"]["kind"] == "calibrate" and meta["outcome"] == "completed"
        metrics = json.loads((runs[0] / "metrics.json").read_text())
        assert metrics["program"]["peak_requested_C"] == 85.0
        assert metrics["program"]["problems"]
        assert d.status()["state"] == "idle"
