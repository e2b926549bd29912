"""Run records: crash tolerance, atomic metadata, and the reader."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from vo2rig.config.schema import ConfigError
from vo2rig.loop.cycle import TickRecord
from vo2rig.recording import COLUMNS, RunWriter, atomic_write_json, load_run

REPO = Path(__file__).resolve().parents[2]

WRITER_SCRIPT = """
import sys, time
from pathlib import Path
from vo2rig.loop.cycle import TickRecord
from vo2rig.recording import RunWriter
w = RunWriter(Path(sys.argv[1]), sync_interval_s=0.2)
w.write_meta({"outcome": None})
rec = TickRecord()
k = 0
while True:
    rec.t_s = k * 0.125
    rec.reference = 30.0
    rec.current_cmd_A = -0.5
    w.record(rec)
    k += 1
    if k % 50 == 0:
        print(k, flush=True)
    time.sleep(0.001)
"""


@pytest.mark.subprocess
@pytest.mark.wallclock
def test_writer_killed_mid_run_loses_nothing_flushed(tmp_path: Path) -> None:
    run_dir = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-c", WRITER_SCRIPT, str(run_dir)],
                            stdout=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPATH": str(REPO)})
    for _ in range(4):
        written = int(proc.stdout.readline())
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=10)
    run = load_run(run_dir)
    assert len(run) >= written  # every row reported as written is there
    assert np.all(np.diff(run["t_s"]) == 0.125)
    assert run.meta == {"outcome": None}
    assert run.metrics is None


def test_truncated_last_line_is_dropped(tmp_path: Path) -> None:
    w = RunWriter(tmp_path / "r", background_sync=False)
    rec = TickRecord()
    for k in range(10):
        rec.t_s = k * 0.125
        w.record(rec)
    w.close()
    path = tmp_path / "r" / "samples.csv"
    path.write_text(path.read_text() + "1.2500,3.0,1.0")  # a crash mid-row
    run = load_run(tmp_path / "r")
    assert len(run) == 10 and run.truncated_rows == 1
    assert list(run.samples) == list(COLUMNS)


def test_corrupt_middle_row_is_a_clear_error(tmp_path: Path) -> None:
    w = RunWriter(tmp_path / "r", background_sync=False)
    rec = TickRecord()
    for _ in range(3):
        w.record(rec)
    w.close()
    path = tmp_path / "r" / "samples.csv"
    lines = path.read_text().splitlines()
    lines[2] = "1,2"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(ConfigError, match=r"samples.csv: line 3: expected 13 fields, got 2"):
        load_run(tmp_path / "r")


def test_not_a_run_directory(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="not a run directory"):
        load_run(tmp_path)


def test_meta_write_is_atomic(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    target = tmp_path / "meta.json"
    atomic_write_json(target, {"outcome": None, "n": 1})

    def boom(src: object, dst: object) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError):
        atomic_write_json(target, {"outcome": "completed", "n": 2})
    # the old file is intact: readers never see a half-written meta.json
    assert json.loads(target.read_text()) == {"outcome": None, "n": 1}


def test_rows_are_flushed_as_they_are_written(tmp_path: Path) -> None:
    w = RunWriter(tmp_path / "r", background_sync=False)
    rec = TickRecord()
    rec.t_s = 1.0
    w.record(rec)
    # another reader sees the row at once, without close()
    assert load_run(tmp_path / "r")["t_s"].tolist() == [0.0]  # from the run's first row
    rec.t_s = 1.125
    w.record(rec)
    assert load_run(tmp_path / "r")["t_s"].tolist() == [0.0, 0.125]
    w.close()


@pytest.mark.wallclock
def test_background_fsync_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    calls = []
    real = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (calls.append(fd), real(fd)))
    w = RunWriter(tmp_path / "r", sync_interval_s=0.05)
    time.sleep(0.3)
    w.close()
    assert len(calls) >= 3


def test_csv_opens_as_a_plain_table(tmp_path: Path) -> None:
    import csv

    w = RunWriter(tmp_path / "r", background_sync=False)
    rec = TickRecord()
    rec.reference = float("nan")  # idle ticks have no reference
    w.record(rec)
    w.close()
    with open(tmp_path / "r" / "samples.csv") as f:
        rows = list(csv.DictReader(f))
    assert rows[0]["reference"] == "nan" and float(rows[0]["flags"]) == 0
