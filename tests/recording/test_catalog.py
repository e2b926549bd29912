"""The runs catalogue: paging, live or interrupted by the writer's lock, marking interrupted
records, unique run directories under parallel starts."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vo2rig.loop.cycle import TickRecord
from vo2rig.recording import (
    RunWriter,
    create_run,
    is_live,
    list_runs,
    load_run,
    mark_interrupted,
    resolve_runs_dir,
)
from vo2rig.recording.catalog import last_sample_t_s

from _hypothesis_budget import examples

REPO = Path(__file__).resolve().parents[2]


def _record(runs: Path, name: str, outcome: str | None = "completed") -> Path:
    d = runs / name
    d.mkdir(parents=True)
    (d / "samples.csv").write_text("t_s,current_A\n0.0,0.0\n")
    (d / "meta.json").write_text(json.dumps({"run_id": name, "experiment": {"name": "step"},
                                        "controller": {"name": "pid"}, "started": name,
                                        "outcome": outcome}))
    return d


def test_list_runs_is_newest_first_and_paged(tmp_path: Path) -> None:
    names = [f"20260101T0000{i:02d}-step-pid" for i in range(30)]
    for n in names:
        _record(tmp_path, n)
    (tmp_path / "stray").mkdir()  # neither meta.json nor samples.csv: not a record
    (tmp_path / ".new-x").mkdir()  # a record being created
    (tmp_path / "notes.txt").write_text("x")
    newest = sorted(names, reverse=True)
    assert [r["run_id"] for r in list_runs(tmp_path)] == newest
    assert [r["run_id"] for r in list_runs(tmp_path, limit=5)] == newest[:5]
    assert [r["run_id"] for r in list_runs(tmp_path, limit=5, offset=28)] == newest[28:]
    assert list_runs(tmp_path, limit=0) == []
    assert list_runs(tmp_path / "missing") == []
    r = list_runs(tmp_path, limit=1)[0]
    assert r == {"run_dir": str(tmp_path / newest[0]), "run_id": newest[0],
                 "experiment": "step", "controller": "pid", "started": newest[0],
                 "ended": None, "outcome": "completed", "fault": None}


@settings(deadline=None, max_examples=examples(50))  # file system work: no per-example deadline
@given(n=st.integers(0, 12), limit=st.none() | st.integers(0, 15), offset=st.integers(0, 15))
def test_pages_are_slices_of_the_whole_list(tmp_path_factory: pytest.TempPathFactory, n: int,
                                            limit: int | None, offset: int) -> None:
    runs = tmp_path_factory.mktemp("runs")
    for i in range(n):
        _record(runs, f"2026{i:02d}-step-pid")
    whole = [r["run_id"] for r in list_runs(runs)]
    assert len(whole) == n
    end = None if limit is None else offset + limit
    assert [r["run_id"] for r in list_runs(runs, limit, offset)] == whole[offset:end]


def test_pending_outcome_overlays_what_the_disk_refused(tmp_path: Path) -> None:
    d = _record(tmp_path, "r1", outcome=None)
    meta = json.loads((d / "meta.json").read_text())
    pending = {"r1": {**meta, "outcome": "faulted", "fault": {"code": "record_io"}}}
    [r] = list_runs(tmp_path, pending=pending)
    assert r["outcome"] == "faulted" and r["fault"] == {"code": "record_io"}


HOLDER = """
import sys, time
from pathlib import Path
from vo2rig.recording import RunWriter
from vo2rig.loop.cycle import TickRecord
w = RunWriter(Path(sys.argv[1]), background_sync=False)
w.write_meta({"outcome": None})
rec = TickRecord()
for k in range(5):
    rec.t_s = 0.125 * k
    w.record(rec)
print("ready", flush=True)
time.sleep(60)
"""


def test_a_record_is_live_while_its_writer_lives_and_interrupted_once_it_dies(
        tmp_path: Path) -> None:
    run = tmp_path / "runs" / "20260101T000000-step-pid"
    proc = subprocess.Popen([sys.executable, "-c", HOLDER, str(run)], stdout=subprocess.PIPE,
                            text=True, env={**os.environ, "PYTHONPATH": str(REPO)})
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
        assert is_live(run)
        assert [r["outcome"] for r in list_runs(run.parent)] == [None]
        assert mark_interrupted(run.parent) == []  # a live run is left alone
        assert json.loads((run / "meta.json").read_text())["outcome"] is None
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    assert not is_live(run)  # the kernel released the lock with the process
    assert [r["outcome"] for r in list_runs(run.parent)] == ["interrupted"]
    assert mark_interrupted(run.parent) == [run.name]
    meta = json.loads((run / "meta.json").read_text())
    assert meta["outcome"] == "interrupted"
    assert meta["interrupted"]["last_sample_t_s"] == 0.5
    assert mark_interrupted(run.parent) == []  # once only
    assert len(load_run(run)) == 5


def test_a_finished_record_is_not_live_and_never_marked(tmp_path: Path) -> None:
    meta: dict = {"outcome": None}
    w = create_run(tmp_path, "20260101T000000-step-pid", meta, background_sync=False)
    assert is_live(w.run_dir)
    w.close()
    meta["outcome"] = "completed"
    w.write_final_meta(meta)
    assert not is_live(w.run_dir)
    assert mark_interrupted(tmp_path) == []
    assert [r["outcome"] for r in list_runs(tmp_path)] == ["completed"]
    assert sorted(p.name for p in w.run_dir.iterdir()) == [".lock", "meta.json",
                                                          "samples.csv"]


def test_old_records_without_a_lock_file_are_interrupted(tmp_path: Path) -> None:
    _record(tmp_path, "old", outcome=None)
    assert [r["outcome"] for r in list_runs(tmp_path)] == ["interrupted"]


def test_dead_half_created_records_are_cleaned_at_start_up(tmp_path: Path) -> None:
    dead = tmp_path / ".new-20260101T000000-step-pid-abc"
    dead.mkdir()
    (dead / "samples.csv").write_text("t_s\n")
    mark_interrupted(tmp_path)
    assert not dead.exists()


def test_last_sample_time_skips_a_torn_row(tmp_path: Path) -> None:
    w = RunWriter(tmp_path / "r", background_sync=False)
    rec = TickRecord()
    for k in range(3000):
        rec.t_s = 0.125 * k
        w.record(rec)
    w.close()
    with open(tmp_path / "r" / "samples.csv", "a") as f:
        f.write("999.0,1.0")  # a crash mid-row
    assert last_sample_t_s(tmp_path / "r") == 0.125 * 2999


def test_parallel_creations_get_distinct_directories(tmp_path: Path) -> None:
    """32 records with the same name stem created at once: 32 directories, none lost."""
    barrier = threading.Barrier(32)
    made: list[Path] = []
    errors: list[BaseException] = []

    def one() -> None:
        try:
            barrier.wait()
            meta: dict = {"outcome": None}
            w = create_run(tmp_path, "20260101T000000-step-pid", meta, background_sync=False)
            assert meta["run_id"] == w.run_dir.name
            made.append(w.run_dir)
            w.close()
            w.write_final_meta({**meta, "outcome": "completed"})
        except BaseException as exc:  # reported below
            errors.append(exc)

    threads = [threading.Thread(target=one) for _ in range(32)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    assert len(set(made)) == 32
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in made)
    for d in made:
        assert json.loads((d / "meta.json").read_text())["run_id"] == d.name


@pytest.mark.subprocess
def test_eight_simulations_at_once_into_one_runs_directory(tmp_path: Path) -> None:
    runs = tmp_path / "runs"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    procs = [subprocess.Popen(
        [sys.executable, "-m", "vo2rig", "simulate", "step", "--controller", "pid",
         "--set", "hold_s=1", "--set", "initial_s=1", "--set", "settle_s=1",
         "--seed", str(i), "--out", str(runs), "--json"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env) for i in range(8)]
    results = []
    for p in procs:
        out, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
        results.append(json.loads(out))
    assert [r["outcome"] for r in results] == ["completed"] * 8
    dirs = {r["run_dir"] for r in results}
    assert len(dirs) == 8
    assert sorted(str(p) for p in runs.iterdir()) == sorted(dirs)
    assert [r["outcome"] for r in list_runs(runs)] == ["completed"] * 8


def test_runs_dir_lookup(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("STATE_DIRECTORY", raising=False)
    assert resolve_runs_dir("x", tmp_path) == Path("x")
    assert resolve_runs_dir(None, tmp_path) == tmp_path
    assert resolve_runs_dir(None, None) == Path("runs")
    monkeypatch.setenv("STATE_DIRECTORY", "/var/lib/vo2rig:/other")
    assert resolve_runs_dir(None, None) == Path("/var/lib/vo2rig/runs")


def test_a_record_directory_has_the_usual_mode(tmp_path: Path) -> None:
    """Not mkdtemp's 0700: the service's group reads the records."""
    (tmp_path / "plain").mkdir()
    w = create_run(tmp_path / "runs", "r", {}, background_sync=False)
    w.abandon()
    assert w.run_dir.stat().st_mode == (tmp_path / "plain").stat().st_mode
