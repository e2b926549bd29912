"""The fast paths change no result: a calibration with the baseline commit's code and with
this checkout's gives the same model file text and the same sweep trajectories.

`bench/calibration_cost.py` runs both (the baseline's `vo2rig/` from `git archive`, each in
its own process with one BLAS thread, whose count changes least-squares results' last bits)
and compares hashes of the model file's text (without the wall-clock `created` and
`recording` lines) and of the samples. Here one `robustness` held-out draw (a campaign's
calibration: every cycle, fit and fast path) on shortened cycles (`--cycles`); the same
comparison at full size, on the nominal rig too, with the CPU of each side:
`python bench/calibration_cost.py --draws nominal,7`.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
BENCH = ROOT / "bench" / "calibration_cost.py"
# rate (C/s), hold and settle (s) of every cycle: draw 7 follows them at the standard peak
CYCLES = "0.5,5,10"


@pytest.mark.slow
@pytest.mark.subprocess
@pytest.mark.timeout(900)
def test_calibration_equals_the_baseline_code() -> None:
    sys.path.insert(0, str(BENCH.parent))
    try:
        from calibration_cost import BASELINE
    finally:
        sys.path.remove(str(BENCH.parent))
    have = subprocess.run(["git", "-C", str(ROOT), "cat-file", "-e", f"{BASELINE}^{{commit}}"],
                          capture_output=True)
    assert have.returncode == 0, (f"the baseline commit {BASELINE} is not in this clone's "
                                  "history (a shallow clone?): `git fetch --unshallow`")
    out = subprocess.run([sys.executable, str(BENCH), "--draws", "7", "--cycles", CYCLES,
                          "--json"], cwd=ROOT, capture_output=True, text=True, timeout=850)
    assert out.returncode in (0, 1), out.stderr
    summary = json.loads(out.stdout)
    assert summary["cycles"] == CYCLES and [r["draw"] for r in summary["rows"]] == ["7"]
    for row in summary["rows"]:
        assert row["old"]["model_hash"] == row["new"]["model_hash"], row
        assert row["old"]["samples_hash"] == row["new"]["samples_hash"], row
    assert summary["same_model_text"] and summary["same_trajectories"]
