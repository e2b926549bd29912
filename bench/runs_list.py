"""Benchmark: listing a runs directory of many records, the catalogue against the old listing.

Usage: python bench/runs_list.py [--records 1000] [--limit 20] [--repeat 5] [--json]

Makes `records` run directories with a realistic meta.json (the full resolved config,
about 10 kB) and samples.csv, then times, best of `repeat`:
- baseline: the previous listing (sorted directory walk reading every meta.json, with
  `limit` applied only after reading),
- `list_runs(limit)`: the first page, `list_runs(limit, offset)` a page near the end, and
  `list_runs()` everything (the catalogue reads only the meta.json files of the page, plus
  a liveness check for records without an outcome).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from vo2rig.config.rig import load_config
from vo2rig.config.schema import to_plain
from vo2rig.recording.catalog import list_runs

REPO = Path(__file__).resolve().parents[1]


def baseline_list_runs(runs_dir: Path, limit: int | None = None) -> list[dict[str, Any]]:
    """The listing as it was: every directory's meta.json read, in name order."""
    out: list[dict[str, Any]] = []
    if not runs_dir.exists():
        return out
    for d in sorted((p for p in runs_dir.iterdir() if p.is_dir()), reverse=True):
        try:
            meta = json.loads((d / "meta.json").read_text())
        except (OSError, json.JSONDecodeError):
            meta = {}
        out.append({
            "run_dir": str(d), "run_id": d.name,
            "experiment": (meta.get("experiment") or {}).get("name"),
            "controller": (meta.get("controller") or {}).get("name"),
            "started": meta.get("started"), "ended": meta.get("ended"),
            "outcome": meta.get("outcome"), "fault": meta.get("fault"),
        })
        if limit is not None and len(out) >= limit:
            break
    return out


def make_records(runs: Path, n: int) -> None:
    resolved = to_plain(load_config(REPO / "config" / "rig.yaml").rig)
    for i in range(n):
        name = f"2026{i // 86400 + 1:04d}T{i % 86400:06d}-step-hinf"
        d = runs / name
        d.mkdir(parents=True)
        (d / "samples.csv").write_text("t_s,current_A\n0.0,0.0\n")
        (d / ".lock").write_text("1\n")
        (d / "meta.json").write_text(json.dumps({
            "run_id": name, "experiment": {"name": "step", "params": {"hold_s": 15}},
            "controller": {"name": "hinf"}, "config": {"resolved": resolved},
            "started": name, "ended": name,
            # every 10th record died without an outcome: the liveness check runs for it
            "outcome": None if i % 10 == 0 else "completed", "fault": None,
        }, indent=2))


def best_ms(fn: Callable[[], object], repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t) * 1e3)
    return min(times)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--records", type=int, default=1000)
    parser.add_argument("--limit", type=int, default=20)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        runs = Path(tmp) / "runs"
        make_records(runs, args.records)
        meta_kb = (next(runs.iterdir()) / "meta.json").stat().st_size / 1024
        assert [r["run_id"] for r in list_runs(runs, args.limit)] == [
            r["run_id"] for r in baseline_list_runs(runs, args.limit)]
        n, lim, rep = args.records, args.limit, args.repeat
        result = {
            "records": n, "meta_kB": round(meta_kb, 1), "limit": lim,
            "baseline_all_ms": best_ms(lambda: baseline_list_runs(runs), rep),
            "catalog_all_ms": best_ms(lambda: list_runs(runs), rep),
            "baseline_page_ms": best_ms(lambda: baseline_list_runs(runs, lim), rep),
            "catalog_page_ms": best_ms(lambda: list_runs(runs, lim), rep),
            "catalog_last_page_ms": best_ms(lambda: list_runs(runs, lim, n - lim), rep),
        }
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"{n} records, meta.json {result['meta_kB']} kB, best of {rep}:")
    print(f"  everything             baseline {result['baseline_all_ms']:8.1f} ms   "
          f"catalog {result['catalog_all_ms']:8.1f} ms")
    print(f"  first page of {lim:<4d}     baseline {result['baseline_page_ms']:8.1f} ms   "
          f"catalog {result['catalog_page_ms']:8.1f} ms")
    print(f"  last page of {lim:<4d}      baseline        -      "
          f"catalog {result['catalog_last_page_ms']:8.1f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
