"""Benchmark: `cascade`'s tick for one rig against a baseline, and its points in the batch engine.

Usage: python bench/cascade_batch.py [--baseline-rev REV] [--seconds 20] [--sizes 16,64]
                                     [--experiment multisine] [--scalar-points 3] [--json]

Per tick (N = 1, the daemon's and `simulate`'s path), `cascade` on the experiment through
`ControlCycle.tick` on the virtual clock, as bench/one_tick.py measures it:
- `cycle_us`: the cycle's own time per tick without the driver's I/O (median);
- `simulate_us`: the whole run's CPU time per tick (the simulated rig, the record).
Per point: `simulate` one point after another (`scalar_s_per_point`, CPU per point), and
`prepare_batch` + `run_batch` on N noise seeds at once (`batch_s_per_point[N=..]`, CPU
divided by N; only where the tree has cascade's batch form).

The baseline is the package at `--baseline-rev` (default: the merge base with main),
exported with `git archive` and run in a child process, interleaved with this tree's runs
(A B A B) so both see the same machine load; each figure is the smallest over the rounds.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "bench"))

from _baseline import ab_best, baseline_rev  # noqa: E402


def measure(repo: Path, experiment: str, seconds: float, sizes: list[int],
            scalar_points: int) -> dict[str, float]:
    """Runs in the child: the package found on sys.path is the one measured."""
    from vo2rig.clock import VirtualClock
    from vo2rig.config.rig import load_config
    from vo2rig.config.schema import ConfigError
    from vo2rig.experiments.batch import prepare_batch, run_batch
    from vo2rig.experiments.bench import Bench
    from vo2rig.experiments.simulate import simulate
    from vo2rig.loop.cycle import Request, TickRecord

    loaded = load_config(repo / "config" / "rig.yaml")
    overrides: dict[str, Any] = ({"duration_s": seconds, "initial_s": min(10.0, seconds / 2)}
                                 if experiment.startswith("multisine") else {})
    out: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        bench = Bench(loaded, VirtualClock(), runs_dir=tmp, sim_seed=1)
        prepared = bench.prepare(experiment, "cascade", overrides, 1)
        own: list[float] = []

        def capture(rec: TickRecord) -> None:
            own.append(rec.compute_s - rec.io_s)

        bench.cycle.listeners.append(capture)
        bench.open()
        t0 = time.process_time()
        try:
            bench.cycle.submit(Request("start", prepared.run))
            bench.runner.run(until=lambda c: prepared.done)
        finally:
            bench.close()
        wall = time.process_time() - t0
        assert prepared.run.outcome == "completed", prepared.run.fault
        own.sort()
        out["cycle_us"] = own[len(own) // 2] * 1e6
        out["simulate_us"] = wall / len(own) * 1e6
        t0 = time.process_time()
        for i in range(scalar_points):
            res = simulate(loaded, experiment, "cascade", seed=i + 1, overrides=overrides,
                           runs_dir=tmp)
            assert res.prepared.run.outcome == "completed"
        out["scalar_s_per_point"] = (time.process_time() - t0) / scalar_points
        for n in sizes:
            seeds = list(range(1, n + 1))
            t0 = time.process_time()
            try:
                points = prepare_batch(loaded, experiment, "cascade", [loaded.rig.plant] * n,
                                       seeds=seeds, program_seeds=seeds, overrides=overrides)
                batch = run_batch(loaded.rig, points)
            except (NotImplementedError, ConfigError):
                break  # a tree without cascade's batch form (it binds no hysteresis model)
            dt = time.process_time() - t0
            assert all(o == "completed" for o in batch.outcome), batch.fault_code
            out[f"batch_s_per_point[N={n}]"] = dt / n
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline-rev", default=None,
                        help="the revision measured as the baseline (default: merge-base "
                             "with main)")
    parser.add_argument("--experiment", default="multisine",
                        help="the experiment the points run (multisine, step, ...)")
    parser.add_argument("--seconds", type=float, default=20.0,
                        help="length of a multisine run")
    parser.add_argument("--sizes", default="16,64", help="batch sizes N, comma-separated")
    parser.add_argument("--scalar-points", type=int, default=3,
                        help="points through `simulate` per round")
    parser.add_argument("--rounds", type=int, default=3, help="A/B rounds (the best taken)")
    parser.add_argument("--json", action="store_true", help="print JSON")
    args = parser.parse_args()
    rev = baseline_rev(args.baseline_rev)
    sizes = [int(s) for s in args.sizes.split(",") if s]
    best = ab_best(rev, "cascade_batch",
                   (args.experiment, args.seconds, sizes, args.scalar_points), args.rounds)
    if args.json:
        print(json.dumps({"baseline_rev": rev, **best}, indent=2))
        return 0
    b, t = best["baseline"], best["this"]
    print(f"cascade, {args.experiment}, baseline {rev[:10]}, best of {args.rounds} rounds")
    print(f"{'figure':30s} {'baseline':>10s} {'this':>10s} {'ratio':>7s}")
    for m in ("cycle_us", "simulate_us", "scalar_s_per_point"):
        print(f"{m:30s} {b[m]:10.4g} {t[m]:10.4g} {t[m] / b[m]:7.2f}")
    for m, v in t.items():
        if m.startswith("batch_"):
            print(f"{m:30s} {'-':>10s} {v:10.4g}   scalar / batch "
                  f"{t['scalar_s_per_point'] / v:.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
