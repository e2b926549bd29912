"""`vo2rig rig-check --pulse` on the wall clock, through the serial driver to the emulated
board (backed by the simulated rig): the hardware path, ending at zero current on the board."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from _hil_helpers import REPO, emulator, serial_config

pytestmark = [pytest.mark.hil, pytest.mark.wallclock, pytest.mark.subprocess]


def test_rig_check_pulse_over_the_serial_link(tmp_path: Path) -> None:
    cfg = serial_config(tmp_path, tmp_path / "board")
    with emulator(tmp_path, cfg) as emu:
        t0 = time.monotonic()
        r = subprocess.run([sys.executable, "-m", "vo2rig", "rig-check", "--config", str(cfg),
                            "--pulse", "--pulse-s", "6", "--seconds", "2", "--json"],
                           capture_output=True, text=True, timeout=120,
                           env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"})
        elapsed = time.monotonic() - t0
        rep = json.loads(r.stdout)
        print(json.dumps(rep["pulse"]), f"{elapsed:.1f} s")
        assert r.returncode == 0, [c for c in rep["checks"] if not c["ok"]]
        assert rep["clock"] == "wall" and elapsed >= 8.0  # 2 s read + 6 s pulse, real time
        assert rep["pulse"]["rise_C"] > 1.0 and rep["pulse"]["resistance_change"] < -0.02
        done = time.monotonic()
        deadline = done + 5
        while not (emu.statuses and emu.statuses[-1]["_t"] > done):
            assert time.monotonic() < deadline
            time.sleep(0.05)
        assert emu.last_status()["current_A"] == 0.0
