"""Benchmark: the cost of one tick (N = 1) and of one batch point (N rigs), against a baseline.

Usage: python bench/one_tick.py [--baseline-rev REV] [--seconds 20] [--sizes 64,256]
                                [--controllers pid,hinf-paper,hinf] [--json]

Per tick (N = 1): `ControlCycle.tick` as `vo2rig simulate` runs it on the virtual clock
(the multisine experiment), split into
- `cycle_us`: the cycle's own time per tick, without the driver's I/O (the record's
  `compute_s - io_s`): what the daemon pays per tick on top of its hardware;
- `simulate_us`: the whole `simulate` CPU time per tick (the simulated rig, the record).
Per point (N rigs): `prepare_batch` + `run_batch` of the same experiment on N noise seeds,
CPU time divided by N.

The baseline is the package at `--baseline-rev` (default: the merge base with main),
exported with `git archive` into a temporary directory and run in a child process with
that directory first on the path, interleaved with this tree's runs (A B A B), so both
see the same machine load. Each figure is the smallest over the rounds (on a shared machine
the other processes only ever add to a figure).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "bench"))

from _baseline import ab_best, baseline_rev  # noqa: E402


def measure(repo: Path, controllers: list[str], sizes: list[int], seconds: float
            ) -> dict[str, float]:
    """Runs in the child: the package found on sys.path is the one measured."""
    from vo2rig.clock import VirtualClock
    from vo2rig.config.rig import load_config
    from vo2rig.experiments.batch import prepare_batch, run_batch
    from vo2rig.experiments.bench import Bench
    from vo2rig.loop.cycle import Request, TickRecord

    loaded = load_config(repo / "config" / "rig.yaml")
    overrides = {"duration_s": seconds, "initial_s": min(10.0, seconds / 2)}
    out: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for controller in controllers:
            bench = Bench(loaded, VirtualClock(), runs_dir=tmp, sim_seed=1)
            prepared = bench.prepare("multisine", controller, overrides, 1)
            own: list[float] = []

            def capture(rec: TickRecord, own: list[float] = own) -> None:
                own.append(rec.compute_s - rec.io_s)

            bench.cycle.listeners.append(capture)
            bench.open()
            t0 = time.process_time()
            try:
                bench.cycle.submit(Request("start", prepared.run))
                bench.runner.run(until=lambda c: prepared.done)  # noqa: B023
            finally:
                bench.close()
            wall = time.process_time() - t0
            assert prepared.run.outcome == "completed", prepared.run.fault
            own.sort()
            out[f"cycle_us[{controller}]"] = own[len(own) // 2] * 1e6
            out[f"simulate_us[{controller}]"] = wall / len(own) * 1e6
            for n in sizes:
                seeds = list(range(1, n + 1))
                t0 = time.process_time()
                points = prepare_batch(loaded, "multisine", controller, [loaded.rig.plant] * n,
                                       seeds=seeds, program_seeds=seeds, overrides=overrides)
                res = run_batch(loaded.rig, points)
                dt = time.process_time() - t0
                assert all(o == "completed" for o in res.outcome), res.fault_code
                out[f"batch_us_per_point[{controller},N={n}]"] = dt / n * 1e6
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline-rev", default=None,
                        help="the revision measured as the baseline (default: merge-base "
                             "with main)")
    parser.add_argument("--seconds", type=float, default=20.0,
                        help="length of the multisine run per measurement")
    parser.add_argument("--sizes", default="64,256", help="batch sizes N, comma-separated")
    parser.add_argument("--controllers", default="pid,hinf-paper,hinf",
                        help="controllers, comma-separated")
    parser.add_argument("--rounds", type=int, default=5, help="A/B rounds (the best taken)")
    parser.add_argument("--json", action="store_true", help="print JSON")
    args = parser.parse_args()
    rev = baseline_rev(args.baseline_rev)
    controllers = args.controllers.split(",")
    sizes = [int(s) for s in args.sizes.split(",") if s]
    med = ab_best(rev, "one_tick", (controllers, sizes, args.seconds), args.rounds)
    if args.json:
        print(json.dumps({"baseline_rev": rev, **med}, indent=2))
        return 0
    print(f"baseline {rev[:10]}, best of {args.rounds} rounds, {args.seconds:g} s runs")
    print(f"{'figure':44s} {'baseline':>10s} {'this':>10s} {'ratio':>7s}")
    for m, b in med["baseline"].items():
        t = med["this"][m]
        print(f"{m:44s} {b:10.1f} {t:10.1f} {t / b:7.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
