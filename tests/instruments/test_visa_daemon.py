"""End to end: `vo2rig instrument-emulator` and the daemon on config/rig-visa.yaml.

The emulator is its own process, like the instruments on the LAN: the daemon reaches it
only through pyvisa-py sockets. Its physics is the simulated rig of the same config and
seed, so the run can be compared with the in-process simulation of the same experiment.
"""

from __future__ import annotations

import dataclasses
import json
import signal
import sys
import time
from pathlib import Path

import pytest

from vo2rig.config.rig import load_config
from vo2rig.drivers.config import DriverSection
from vo2rig.experiments.simulate import simulate
from vo2rig.recording.reader import load_run

from _instruments_emulator import emulator_process, free_ports, visa_config

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "daemon"))
from _daemon_helpers import running_daemon

pytest.importorskip("pyvisa_py", reason="the visa extra (pip install 'vo2rig[visa]')")
pytestmark = [pytest.mark.wallclock, pytest.mark.subprocess]

# the shortest step run of the hardware-in-the-loop tests (16 s)
STEP = {"setpoints_um": [14.0, 18.0], "initial_um": 10.0, "initial_s": 8.0,
        "hold_s": 4.0, "settle_s": 1.0}
SETS = [a for k, v in STEP.items() for a in ("--set", f"{k}={json.dumps(v)}")]


def test_step_over_visa_completes_and_matches_the_in_process_simulation(tmp_path: Path) -> None:
    cfg = visa_config(tmp_path, free_ports())
    with emulator_process(cfg), running_daemon(tmp_path, cfg) as d:
        start = d.cli("start", "step", "--controller", "pid", *SETS)
        assert start.returncode == 0, start.stderr
        d.wait_state("running", timeout=10)
        status = d.wait_state("idle", timeout=60)
        deadline = time.monotonic() + 10.0  # the record is finalised off the loop thread
        while True:
            runs = json.loads(d.cli("runs", "--json").stdout)
            if runs[0]["outcome"] or time.monotonic() > deadline:
                break
            time.sleep(0.1)
        run = load_run(runs[0]["run_dir"])
        meta, visa = run.meta, run.metrics
        io_p99_ms = status["loop"]["driver_io_p99_ms"]
        counters = status["driver"]
    assert meta["outcome"] == "completed", meta
    assert visa is not None
    loaded = load_config(cfg)
    in_process = dataclasses.replace(loaded, rig=dataclasses.replace(
        loaded.rig, driver=DriverSection("sim")))
    sim = simulate(in_process, "step", "pid", overrides=STEP,
                   runs_dir=str(tmp_path / "sim")).prepared.metrics
    print(f"visa {visa}\nsim {sim}\ndriver I/O p99 {io_p99_ms} ms, {counters}")
    for key in ("rmse_um", "steady_state_error_um"):
        assert visa[key] == pytest.approx(sim[key], abs=0.5), key
    # the I/O time is printed, not asserted: on a loaded machine it is the machine's (see
    # bench/visa_roles.py for the figures); the driver counts what it rode through
    assert counters["scpi_errors"] == counters["resets"] == counters["bad_replies"] == 0


def test_killing_the_emulator_mid_run_faults_the_daemon_within_a_second(tmp_path: Path) -> None:
    cfg = visa_config(tmp_path, free_ports())
    with emulator_process(cfg) as emu, running_daemon(tmp_path, cfg) as d:
        start = d.cli("start", "step", "--controller", "pid", *SETS)
        assert start.returncode == 0, start.stderr
        d.wait_state("running", timeout=10)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and not (emu.statuses and
                                                   emu.statuses[-1]["current_A"] < -0.05):
            time.sleep(0.05)
        assert emu.statuses[-1]["current_A"] < -0.05  # heating when it is killed
        t_kill = time.monotonic()
        emu.proc.send_signal(signal.SIGKILL)
        emu.proc.wait(timeout=10)
        status = d.wait_state("faulted", timeout=5)
        t_fault = time.monotonic() - t_kill
    print(f"faulted {t_fault:.2f} s after the kill: {status['fault']}")
    assert t_fault < 1.0, t_fault
    assert status["fault"]["code"] == "driver_error", status["fault"]
    assert "driver read failed" in status["fault"]["message"] or \
        "driver write failed" in status["fault"]["message"]
    assert status["last"]["current_A"] == 0.0


def test_abort_then_start_over_visa_drives_current_the_emulator_measures(tmp_path: Path) -> None:
    """The issue's reproduction: start, abort, start again; the second run's current flows
    (the emulator's source drives it, output on) and the daemon shows it measured."""
    cfg = visa_config(tmp_path, free_ports())

    def source(emu_status: dict) -> dict:
        return emu_status["instruments"]["current_source"]

    def heating(emu: object, d: object) -> tuple[dict, dict]:
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline:
            status = d.status()  # type: ignore[attr-defined]
            last = emu.statuses[-1] if emu.statuses else None  # type: ignore[attr-defined]
            if (last and source(last)["driven_A"] < -0.05
                    and (status["last"]["current_meas_A"] or 0.0) < -0.05):
                return last, status
            time.sleep(0.1)
        raise AssertionError(f"no current flows: {emu.statuses[-1:]}, {d.status()}")  # type: ignore[attr-defined]

    with emulator_process(cfg) as emu, running_daemon(tmp_path, cfg) as d:
        assert d.cli("start", "step", "--controller", "pid", *SETS).returncode == 0
        d.wait_state("running", timeout=10)
        heating(emu, d)
        assert d.cli("abort").returncode == 0
        time.sleep(0.5)
        off = source(emu.statuses[-1])
        assert not off["output"] and off["driven_A"] == 0.0
        start = d.cli("start", "step", "--controller", "pid", *SETS)
        assert start.returncode == 0, start.stderr
        emu_status, status = heating(emu, d)
        assert source(emu_status)["output"] and status["fault"] is None
        assert status["last"]["current_meas_A"] == pytest.approx(
            status["last"]["current_cmd_A"], abs=0.3)  # one tick apart, slew-limited
        d.cli("abort")
