"""Benchmark: real-time factor of the full simulated rig (physics + sensors) at 8 Hz ticks.

Usage: python bench/plant.py [--seconds 1000] [--repeat 3] [--json]
Prints the best of `repeat` runs (the least disturbed by the shared machine).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from vo2rig.config.rig import load_config
from vo2rig.experiments.characterize import real_time_factor


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=1000.0)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--config", default=str(Path(__file__).parents[1] / "config/rig.yaml"))
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    rig = load_config(args.config).rig
    runs = [real_time_factor(rig, args.seconds) for _ in range(args.repeat)]
    result = {
        "simulated_s": args.seconds,
        "ticks": int(round(args.seconds / rig.loop.period_s)),
        "internal_steps_per_tick": round(rig.loop.period_s / rig.plant.thermal.internal_step_s),
        "real_time_factor": max(runs),
        "real_time_factor_runs": runs,
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(f"{result['simulated_s']:.0f} s simulated ({result['ticks']} ticks, "
              f"{result['internal_steps_per_tick']} internal steps each): "
              f"real-time factor {result['real_time_factor']:.0f}x "
              f"(runs: {', '.join(f'{r:.0f}' for r in runs)})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
