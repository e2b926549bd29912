"""Benchmark: CPU time of the cascade design (`vo2rig design --controller cascade`'s analysis).

Usage: python bench/cascade_design.py [--repeat 3] [--json]
Runs `design_cascade` on the shipped config twice in the same process: with the batched
frequency sweep of `_hinf_discrete` and, as the baseline, with a point-by-point solve (what
it did before). Prints the best CPU time of each and checks they choose the same design.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from unittest import mock

import numpy as np

from vo2rig.config.rig import load_config
from vo2rig.control import cascade_design
from vo2rig.control.cascade import CascadeGains
from vo2rig.control.config import ControlConfig


def _pointwise(A: np.ndarray, B: np.ndarray, C: np.ndarray, dt: float,
               points: int = 300) -> tuple[float, float]:
    w = np.concatenate([[0.0], np.logspace(-4, math.log10(math.pi / dt), points)])
    eye = np.eye(A.shape[0])
    best, where = 0.0, 0.0
    for wk in w:
        z = complex(math.cos(wk * dt), math.sin(wk * dt))
        v = abs((C @ np.linalg.solve(z * eye - A, B))[0, 0])
        if v > best:
            best, where = float(v), float(wk)
    return best, where


Design = tuple[CascadeGains, cascade_design.CascadeAnalysis, list[dict[str, float]]]


def _timed(cfg: ControlConfig, dt: float, repeat: int) -> tuple[float, Design]:
    best = math.inf
    result = cascade_design.design_cascade(cfg, dt)
    for _ in range(repeat):
        t0 = time.process_time()
        result = cascade_design.design_cascade(cfg, dt)
        best = min(best, time.process_time() - t0)
    return best, result


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--config", default=str(Path(__file__).parents[1] / "config/rig.yaml"))
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    rig = load_config(args.config).rig
    dt = rig.loop.period_s
    batched_s, (g1, a1, _) = _timed(rig.control, dt, args.repeat)
    with mock.patch.object(cascade_design, "_hinf_discrete", _pointwise):
        pointwise_s, (g0, a0, _) = _timed(rig.control, dt, args.repeat)
    result = {
        "batched_cpu_s": batched_s, "pointwise_cpu_s": pointwise_s,
        "speedup": pointwise_s / batched_s,
        "same_design": g1 == g0 and math.isclose(a1.robust_bound, a0.robust_bound,
                                                 rel_tol=1e-9),
        "outer_ki": g1.outer_ki, "robust_stability_bound": a1.robust_bound,
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(f"design_cascade: batched {batched_s:.2f} s CPU, point by point {pointwise_s:.2f} s "
              f"({result['speedup']:.1f}x); same design: {result['same_design']} "
              f"(outer_ki {g1.outer_ki}, bound {a1.robust_bound:.4f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
