"""Run records: one directory per run with samples.csv, meta.json and metrics.json."""

from vo2rig.recording.catalog import (
    INTERRUPTED,
    discard,
    is_live,
    list_runs,
    mark_interrupted,
    resolve_runs_dir,
)
from vo2rig.recording.reader import RunData, load_run
from vo2rig.recording.writer import COLUMNS, RecordError, RunWriter, atomic_write_json, create_run

__all__ = ["COLUMNS", "INTERRUPTED", "RecordError", "RunData", "RunWriter", "atomic_write_json",
           "create_run", "discard", "is_live", "list_runs", "load_run", "mark_interrupted",
           "resolve_runs_dir"]
