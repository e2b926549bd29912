"""The `recording:` section of the rig config."""

from __future__ import annotations

from dataclasses import dataclass

from vo2rig.config.schema import num


@dataclass(frozen=True)
class RecordingConfig:
    # None: --runs-dir, else $STATE_DIRECTORY/runs (systemd), else ./runs
    runs_dir: str | None = None
    fsync_interval_s: float = num(1.0, gt=0, le=1.0)
