"""Self-sensing over family draws: each draw calibrated as a campaign does, minor-loop errors.

Usage: nice python bench/self_sensing_draws.py [--seed-set held-out] [--draws 100]
           [--first 0] [--workers 1] [--out FILE.jsonl] [--family FILE] [--json]

Each draw of the family's seed set is calibrated exactly as `vo2rig campaign` calibrates
it (`vo2rig.campaign.points.calibrate_draw`: `sweep`, `sweep-minor` and `sweep-forc` at the
campaign's default calibration settings; the Preisach weights fitted on the major loop and
the reversal curves, the minor loops never fitted on). One JSON line per draw goes to
`--out` (resumable: draws already there are not recomputed). At the end it prints, over
the draws whose calibration succeeded, the share where the Preisach model's minor-loop
error is at most half the polynomial's (the goal of issue 17: >= 90 % of held-out draws),
on the RMS error (the goal's figure) and on the max error, with the medians and the
number of draws whose calibration failed (the rig could not follow the sweep).

Tune on `design` (the default output file names the seed set); report on `held-out`.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from vo2rig.campaign.points import CalibrationTask, calibrate_draw
from vo2rig.campaign.spec import CalibrationSettings
from vo2rig.plant.family import load_family

REPO = Path(__file__).resolve().parents[1]
POLY = "polynomial_minor_loop_{}_error_um"
HYST = "hysteresis_model_minor_loop_{}_error_um"


def _read(path: Path) -> dict[int, dict[str, Any]]:
    out: dict[int, dict[str, Any]] = {}
    if path.exists():
        for line in path.read_text().splitlines():
            if line.strip():
                row = json.loads(line)
                out[int(row["index"])] = row
    return out


def share(rows: list[dict[str, Any]], figure: str) -> tuple[int, int]:
    """(draws meeting hysteresis <= 0.5 polynomial on `figure` (rms|max), draws counted)."""
    ok = [r for r in rows if r["ok"] and r["figures"].get(POLY.format(figure)) is not None
          and r["figures"].get(HYST.format(figure)) is not None]
    met = sum(1 for r in ok
              if r["figures"][HYST.format(figure)] <= 0.5 * r["figures"][POLY.format(figure)])
    return met, len(ok)


def summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {"draws": len(rows), "calibration_failed": sum(not r["ok"]
                                                                         for r in rows)}
    for fig in ("rms", "max"):
        met, n = share(rows, fig)
        out[f"share_{fig}"] = met / n if n else None
        out[f"met_{fig}"] = met
        out[f"counted_{fig}"] = n
        for label, key in (("polynomial", POLY), ("preisach", HYST)):
            vals = [r["figures"][key.format(fig)] for r in rows
                    if r["ok"] and r["figures"].get(key.format(fig)) is not None]
            out[f"median_{label}_{fig}_um"] = statistics.median(vals) if vals else None
    ratios = [r["figures"][HYST.format("rms")] / r["figures"][POLY.format("rms")]
              for r in rows if r["ok"] and r["figures"].get(POLY.format("rms"))]
    out["worst_rms_ratio"] = max(ratios) if ratios else None
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--family", default=str(REPO / "config/families/lab-spread.yaml"))
    ap.add_argument("--seed-set", default="held-out", choices=("design", "held-out"))
    ap.add_argument("--draws", type=int, default=100)
    ap.add_argument("--first", type=int, default=0)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", help="JSON lines, one per draw (default: "
                                  "self-sensing-<seed set>.jsonl)")
    ap.add_argument("--json", action="store_true", help="print the summary as JSON")
    args = ap.parse_args()
    fam = load_family(args.family)
    _, seed = fam.seed_for(args.seed_set)
    c = CalibrationSettings()
    out = Path(args.out or f"self-sensing-{args.seed_set}.jsonl")
    done = _read(out)
    todo = [i for i in range(args.first, args.first + args.draws) if i not in done]
    tasks = [CalibrationTask(str(fam.path), fam.sha256, seed, i, c.rate_C_per_s, c.hold_s,
                             c.settle_s, c.seed) for i in todo]
    with out.open("a") as fh, ProcessPoolExecutor(max(1, args.workers)) as pool:
        for res in pool.map(calibrate_draw, tasks):
            row = {k: res[k] for k in ("index", "ok", "error", "figures", "cpu_s")}
            fh.write(json.dumps(row) + "\n")
            fh.flush()
            done[row["index"]] = row
            f = row["figures"]
            print(f"draw {row['index']}: " + (
                f"minor-loop RMS polynomial {f[POLY.format('rms')]:.3f} um, Preisach "
                f"{f[HYST.format('rms')]:.3f} um" if row["ok"] else f"failed: {row['error']}"),
                file=sys.stderr, flush=True)
    rows = [done[i] for i in range(args.first, args.first + args.draws) if i in done]
    s = summary(rows)
    if args.json:
        print(json.dumps(s))
    else:
        for k, v in s.items():
            print(f"  {k:32s} {v}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
