"""Benchmark: campaign points/s on 1 and on 2 local workers, side by side (same run).

Usage: python bench/campaign.py [--draws 4] [--campaign FILE] [--repeat 1] [--json]
       python bench/campaign.py --calibrations [--draws 3]   # with / without reversal curves
       python bench/campaign.py --engines [--draws 16]   # scalar vs batch engine, 1 worker
       python bench/campaign.py --batch-calibrations [--draws 10] [--campaign FILE]

Runs the campaign (default: robustness-smoke with `--draws` draws) into fresh temporary
directories with 1 worker, then with 2, alternating when repeated, and prints points/s of
each (wall time including the draws' calibrations and the process start of the workers),
their ratio (goal >= 1.6x on 2 cores) and whether both results.csv are byte-identical. On a
shared machine the ratio is bounded by the cores the other jobs leave free: the load average
at start and end is printed with it.

`--calibrations`: the draws' calibrations (`calibrate_draw`, one process, one after the
other), with the reversal curves and without them (`calibration.reversal_curves`),
alternating draw by draw: CPU seconds of each, their ratio, and whether the self-sensing
models are the same (the model files without their `actuation` section and time stamps).

`--batch-calibrations`: the draws' calibrations through the scalar path (`calibrate_draw`,
one draw after the other) and through the batch path (`calibrate_draws`, all draws in one
batch), in one process: CPU seconds per draw of each, side by side, the batch's split into
its shared cycles and each draw's own fits, the draws the batch handed to the scalar path
(a stage that cannot hold the standard peak), and whether every calibration is the same
(the model files without their creation time).

`--engines`: one worker, the same draws, their calibrations computed once beforehand, then
the points with `engine: scalar` (simulate, one point at a time) and `engine: batch`
(numpy, all draws of an experiment x controller at once): points/s of each, side by side,
and the largest metric difference between the two tables.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

from vo2rig.campaign.points import METRICS
from vo2rig.campaign.runner import run_campaign
from vo2rig.campaign.spec import Campaign, load_campaign

REPO = Path(__file__).resolve().parents[1]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--campaign", default=str(REPO / "config/campaigns/robustness-smoke.yaml"))
    parser.add_argument("--draws", type=int, default=4)
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--engines", action="store_true", help="scalar vs batch engine")
    parser.add_argument("--calibrations", action="store_true",
                        help="calibration CPU time with and without the reversal curves")
    parser.add_argument("--batch-calibrations", action="store_true",
                        help="calibration CPU time per draw, scalar vs batch path")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    campaign = load_campaign(args.campaign)
    campaign = dataclasses.replace(campaign, spec=dataclasses.replace(campaign.spec,
                                                                      draws=args.draws))
    if args.engines:
        return engines(campaign, args.json)
    if args.calibrations:
        return calibrations(campaign, args.json)
    if args.batch_calibrations:
        return batch_calibrations(campaign, args.json)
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


def _sensing_part(model_text: str) -> str:
    """The model file without its hysteresis (actuation) model and its time stamps."""
    keep = model_text.split("\nactuation:")[0].splitlines()
    return "\n".join(x for x in keep if not x.startswith(("created:", "recording:")))


def calibrations(campaign: Campaign, as_json: bool) -> int:
    from vo2rig.campaign.points import calibrate_draw
    from vo2rig.campaign.runner import _calibration_task

    load_start = os.getloadavg()
    rows = []
    for index in range(campaign.spec.first_draw, campaign.spec.first_draw + campaign.spec.draws):
        task = _calibration_task(campaign, index)
        res = {flag: calibrate_draw(dataclasses.replace(task, reversal_curves=flag))
               for flag in (True, False)}
        rows.append({"draw": index, "ok": [res[True]["ok"], res[False]["ok"]],
                     "cpu_s_with": res[True]["cpu_s"], "cpu_s_without": res[False]["cpu_s"],
                     "same_self_sensing_model": res[True]["ok"] and res[False]["ok"]
                     and _sensing_part(res[True]["model_text"])
                     == _sensing_part(res[False]["model_text"])})
    with_s = sum(r["cpu_s_with"] for r in rows)
    without_s = sum(r["cpu_s_without"] for r in rows)
    result: dict[str, Any] = {
              "campaign": campaign.name, "draws": len(rows), "load_average_start": load_start,
              "load_average_end": os.getloadavg(), "draws_detail": rows,
              "cpu_s_per_draw_with": with_s / len(rows),
              "cpu_s_per_draw_without": without_s / len(rows),
              "with_vs_without": with_s / without_s,
              "same_self_sensing_models": all(r["same_self_sensing_model"] for r in rows)}
    if as_json:
        print(json.dumps(result))
        return 0
    print(f"{campaign.name}: {len(rows)} calibrations each way, one process, load average "
          f"{load_start[0]:.1f} at start, {result['load_average_end'][0]:.1f} at end")
    for r in rows:
        print(f"  draw {r['draw']}: with reversal curves {r['cpu_s_with']:.2f} s CPU, without "
              f"{r['cpu_s_without']:.2f} s; same self-sensing model: "
              f"{r['same_self_sensing_model']}")
    print(f"  per draw: {result['cpu_s_per_draw_with']:.2f} vs "
          f"{result['cpu_s_per_draw_without']:.2f} s CPU: {result['with_vs_without']:.1f}x")
    return 0


def _comparable(cal: dict[str, Any]) -> dict[str, Any]:
    out = {k: v for k, v in cal.items() if k != "cpu_s"}
    if out.get("model_text"):
        out["model_text"] = "\n".join(x for x in out["model_text"].splitlines()
                                      if not x.startswith("created:"))
    return out


def batch_calibrations(campaign: Campaign, as_json: bool) -> int:
    import time

    from vo2rig.campaign.points import CalibrationBatchTask, calibrate_draw, calibrate_draws
    from vo2rig.campaign.runner import _calibration_task

    load_start = os.getloadavg()
    indices = list(range(campaign.spec.first_draw,
                         campaign.spec.first_draw + campaign.spec.draws))
    tasks = [_calibration_task(campaign, i) for i in indices]
    scalar = [calibrate_draw(t) for t in tasks]
    cpu = time.process_time()
    batch = calibrate_draws(CalibrationBatchTask(tuple(tasks)))
    batch_cpu = time.process_time() - cpu
    rows = [{"draw": i, "ok": s["ok"], "cpu_s_scalar": s["cpu_s"], "cpu_s_batch": b["cpu_s"],
             "path": "scalar" if i in batch["scalar_indices"] else "batch",
             "same": _comparable(s) == _comparable(b)}
            for i, s, b in zip(indices, scalar, batch["results"], strict=True)]
    n = len(rows)
    s_total = sum(r["cpu_s_scalar"] for r in rows)
    result = {"campaign": campaign.name, "draws": n, "load_average_start": load_start,
              "load_average_end": os.getloadavg(), "draws_detail": rows,
              "cpu_s_per_draw_scalar": s_total / n, "cpu_s_per_draw_batch": batch_cpu / n,
              "batch_cycles_cpu_s_per_draw": batch["cycles_cpu_s"] / n,
              "scalar_vs_batch": s_total / batch_cpu,
              "to_scalar_path": batch["scalar_indices"],
              "identical": all(r["same"] for r in rows)}
    if as_json:
        print(json.dumps(result))
        return 0
    print(f"{campaign.name}: {n} calibrations each way, one process, load average "
          f"{load_start[0]:.1f} at start, {result['load_average_end'][0]:.1f} at end")
    for r in rows:
        print(f"  draw {r['draw']}: scalar {r['cpu_s_scalar']:.2f} s CPU, batch "
              f"{r['cpu_s_batch']:.2f} s ({r['path']} path); same calibration: {r['same']}")
    print(f"  per draw: scalar {result['cpu_s_per_draw_scalar']:.2f} s CPU, batch "
          f"{result['cpu_s_per_draw_batch']:.2f} s (of which the shared cycles "
          f"{result['batch_cycles_cpu_s_per_draw']:.2f} s): "
          f"{result['scalar_vs_batch']:.2f}x; all identical: {result['identical']}")
    return 0


def engines(campaign: Campaign, as_json: bool) -> int:
    load_start = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="vo2rig-bench-engines-") as tmp:
        first = Path(tmp) / "calibrate"
        run_campaign(campaign, first, workers=2, figures=False)  # calibrations (and points)
        res: dict[str, dict[str, Any]] = {}
        for engine in ("scalar", "batch"):
            c = dataclasses.replace(campaign, spec=dataclasses.replace(campaign.spec,
                                                                       engine=engine))
            out = Path(tmp) / engine
            shutil.copytree(first / "calibrations", out / "calibrations")
            stats = run_campaign(c, out, workers=1, figures=False)
            res[engine] = {"wall_s": stats.wall_s, "points": stats.points_computed,
                           "points_per_s": stats.points_per_s,
                           "cpu_s_per_point": stats.cpu_s / max(1, stats.points_computed),
                           "rows": list(csv.DictReader((out / "results.csv").open()))}
    diff = 0.0
    for a, b in zip(res["scalar"].pop("rows"), res["batch"].pop("rows"), strict=True):
        for m in METRICS:
            if a[m] and b[m]:
                diff = max(diff, abs(float(a[m]) - float(b[m])))
    ratio = res["batch"]["points_per_s"] / res["scalar"]["points_per_s"]
    result = {"campaign": campaign.name, "draws": campaign.spec.draws,
              "load_average_start": load_start, "load_average_end": os.getloadavg(),
              "engines": res, "batch_vs_scalar": ratio, "max_metric_difference": diff}
    if as_json:
        print(json.dumps(result))
        return 0
    print(f"{campaign.name}, {campaign.spec.draws} draws, points only (calibrations reused), "
          f"1 worker, load average {load_start[0]:.1f} at start, "
          f"{result['load_average_end'][0]:.1f} at end")
    for e, r in res.items():
        print(f"  {e:6s}: {r['points_per_s']:.3f} points/s (wall {r['wall_s']:.1f} s, CPU "
              f"{r['cpu_s_per_point']:.3f} s per point)")
    print(f"  batch vs scalar: {ratio:.1f}x; largest metric difference {diff:.2g} "
          f"(the scalar metrics come from the record's 4-decimal CSV)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
