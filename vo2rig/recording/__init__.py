"""Run records: one directory per run with samples.csv, meta.json and metrics.json."""

from vo2rig.recording.reader import RunData, load_run
from vo2rig.recording.writer import COLUMNS, RunWriter, atomic_write_json

__all__ = ["COLUMNS", "RunData", "RunWriter", "atomic_write_json", "load_run"]
