"""Benchmark: campaign points/s on 1 and on 2 local workers, side by side (same run).

Usage: python bench/campaign.py [--draws 4] [--campaign FILE] [--repeat 1] [--json]

Runs the campaign (default: robustness-smoke with `--draws` draws) into fresh temporary
directories with 1 worker, then with 2, alternating when repeated, and prints points/s of
each (wall time including the draws' calibrations and the process start of the workers),
their ratio (goal >= 1.6x on 2 cores) and whether both results.csv are byte-identical. On a
shared machine the ratio is bounded by the cores the other jobs leave free: the load average
at start and end is printed with it.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import tempfile
from pathlib import Path

from vo2rig.campaign.runner import run_campaign
from vo2rig.campaign.spec import load_campaign

REPO = Path(__file__).resolve().parents[1]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--campaign", default=str(REPO / "config/campaigns/robustness-smoke.yaml"))
    parser.add_argument("--draws", type=int, default=4)
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    campaign = load_campaign(args.campaign)
    campaign = dataclasses.replace(campaign, spec=dataclasses.replace(campaign.spec,
                                                                      draws=args.draws))
    load_start = os.getloadavg()
    runs: dict[int, list[dict[str, float]]] = {1: [], 2: []}
    csv: dict[int, bytes] = {}
    with tempfile.TemporaryDirectory(prefix="vo2rig-bench-campaign-") as tmp:
        for r in range(args.repeat):
            for workers in (1, 2):
                out = Path(tmp) / f"w{workers}-{r}"
                stats = run_campaign(campaign, out, workers=workers, figures=False)
                runs[workers].append({"wall_s": stats.wall_s, "points": stats.points_computed,
                                      "points_per_s": stats.points_per_s})
                csv[workers] = (out / "results.csv").read_bytes()
    best = {w: max(x["points_per_s"] for x in v) for w, v in runs.items()}
    result = {
        "campaign": campaign.name, "draws": args.draws, "points": len(campaign.points()),
        "cpu_count": os.cpu_count(), "load_average_start": load_start,
        "load_average_end": os.getloadavg(), "runs": runs,
        "points_per_s_1_worker": best[1], "points_per_s_2_workers": best[2],
        "speedup_2_vs_1": best[2] / best[1] if best[1] else None,
        "identical_results": csv[1] == csv[2],
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(f"{campaign.name}, {args.draws} draws, {result['points']} points "
              f"(+{args.draws} calibrations), {os.cpu_count()} cores, load average "
              f"{load_start[0]:.1f} at start, {result['load_average_end'][0]:.1f} at end")
        for w in (1, 2):
            walls = ", ".join(f"{x['wall_s']:.1f}" for x in runs[w])
            print(f"  {w} worker{'s' if w > 1 else ' '}: {best[w]:.3f} points/s (wall {walls} s)")
        print(f"  2 vs 1 workers: {result['speedup_2_vs_1']:.2f}x (goal >= 1.6x); "
              f"results identical: {result['identical_results']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
