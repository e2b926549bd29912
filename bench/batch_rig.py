"""Benchmark: campaign points per second on one core, the scalar pipeline vs the batch path.

Usage: python bench/batch_rig.py [--sizes 1,100,1000] [--experiments step,multisine]
                                 [--controller hinf] [--scalar-points 3] [--json]

Scalar: `simulate` (the real pipeline: bench, loop, record, metrics), one point after
another (measured again before each batch), on the nominal rig with a different noise
seed per point. Batch: `prepare_batch` + `run_batch` on N such points at once. Both in
this process, one after the other, so the machine's load affects both alike; the figures
are points per second of wall time.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path
from typing import Any

from vo2rig.config.rig import load_config
from vo2rig.experiments.batch import prepare_batch, run_batch
from vo2rig.experiments.simulate import simulate

CONFIG = Path(__file__).resolve().parents[1] / "config" / "rig.yaml"


def scalar_rate(loaded: Any, experiment: str, controller: str, points: int) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        simulate(loaded, experiment, controller, seed=10_000, runs_dir=tmp)  # warm caches
        t0 = time.perf_counter()
        for i in range(points):
            res = simulate(loaded, experiment, controller, seed=i + 1, runs_dir=tmp)
            assert res.prepared.run.outcome == "completed"
        return points / (time.perf_counter() - t0)


def batch_rate(loaded: Any, experiment: str, controller: str, n: int) -> tuple[float, int]:
    plants = [loaded.rig.plant] * n
    seeds = list(range(1, n + 1))
    t0 = time.perf_counter()
    points = prepare_batch(loaded, experiment, controller, plants, seeds=seeds,
                           program_seeds=seeds)
    res = run_batch(loaded.rig, points)
    dt = time.perf_counter() - t0
    return n / dt, sum(o == "completed" for o in res.outcome)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="1,100,1000")
    parser.add_argument("--experiments", default="step,multisine")
    parser.add_argument("--controller", default="hinf")
    parser.add_argument("--scalar-points", type=int, default=3)
    parser.add_argument("--config", default=str(CONFIG))
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    loaded = load_config(args.config)
    sizes = [int(s) for s in args.sizes.split(",")]
    rows = []
    for exp in args.experiments.split(","):
        batch_rate(loaded, exp, args.controller, 1)  # warm the table and controller caches
        for n in sizes:
            # the baseline right before each batch: the shared machine's load drifts
            scalar = scalar_rate(loaded, exp, args.controller, args.scalar_points)
            rate, completed = batch_rate(loaded, exp, args.controller, n)
            rows.append({"experiment": exp, "controller": args.controller, "n": n,
                         "scalar_points_per_s": scalar, "batch_points_per_s": rate,
                         "speedup": rate / scalar, "completed": completed})
            if not args.json:
                r = rows[-1]
                print(f"{exp:10s} N={n:5d}  scalar {scalar:7.2f} points/s  batch "
                      f"{rate:8.2f} points/s  {r['speedup']:6.1f}x  ({completed}/{n} completed)",
                      flush=True)
    if args.json:
        print(json.dumps(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
