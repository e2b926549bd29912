"""Writing a run record as it happens.

`samples.csv` gets one row per tick, written and flushed on the tick (so a
crash of the process loses nothing that was flushed: it is in the kernel's
page cache), and fsynced at least once a second by a small I/O-only thread (so
a crash of the machine loses at most the last second). `meta.json` is written
atomically (temporary file, fsync, rename) at start and at end.
"""

from __future__ import annotations

import contextlib
import json
import os
import threading
from pathlib import Path
from typing import Any

COLUMNS = (
    "t_s", "reference", "deflection_self_um", "deflection_actual_um", "resistance_ohm",
    "temperature_C", "controller_A", "noise_A", "current_A", "lateness_ms", "flags",
)
# The reference's unit depends on the experiment's mode (um, C or A); meta.json names it.
_ROW = "{:.4f},{:.6g},{:.4f},{:.4f},{:.6g},{:.4f},{:.6f},{:.6f},{:.6f},{:.3f},{:d}\n"


def atomic_write_json(path: Path, data: Any) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump(data, f, indent=2, sort_keys=False, default=str)
        f.write("\n")
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


class RunWriter:
    def __init__(self, run_dir: Path, sync_interval_s: float = 1.0,
                 background_sync: bool = True) -> None:
        self.run_dir = run_dir
        run_dir.mkdir(parents=True, exist_ok=False)
        self.samples_path = run_dir / "samples.csv"
        # open for the run's whole life; close() ends it
        self._f = open(self.samples_path, "w", encoding="utf-8", buffering=1 << 16)  # noqa: SIM115
        self._f.write(",".join(COLUMNS) + "\n")
        self._f.flush()
        self.rows = 0
        self.closed = False
        self._stop = threading.Event()
        self._interval = sync_interval_s
        self._syncer: threading.Thread | None = None
        if background_sync:
            self._syncer = threading.Thread(target=self._sync_loop, name="vo2rig-fsync",
                                            daemon=True)
            self._syncer.start()

    def write_meta(self, meta: dict[str, Any]) -> None:
        atomic_write_json(self.run_dir / "meta.json", meta)

    def write_metrics(self, metrics: dict[str, Any]) -> None:
        atomic_write_json(self.run_dir / "metrics.json", metrics)

    def record(self, rec: Any) -> None:
        """One tick's row (a TickRecord). Called on the tick path: format, write, flush."""
        if self.closed:
            return
        self._f.write(_ROW.format(
            rec.t_s, rec.reference, rec.deflection_self_um, rec.deflection_actual_um,
            rec.resistance_ohm, rec.temperature_C, rec.controller_A, rec.noise_A, rec.current_A,
            rec.lateness_s * 1e3, rec.flags,
        ))
        self._f.flush()
        self.rows += 1

    def _sync_loop(self) -> None:
        while not self._stop.wait(self._interval):
            self.sync()

    def sync(self) -> None:
        with contextlib.suppress(OSError, ValueError):  # closed meanwhile: close() synced
            os.fsync(self._f.fileno())

    def close(self) -> None:
        if self._f.closed:
            return
        self.closed = True
        self._stop.set()
        if self._syncer is not None:
            self._syncer.join(timeout=2.0)
        self._f.flush()
        os.fsync(self._f.fileno())
        self._f.close()
