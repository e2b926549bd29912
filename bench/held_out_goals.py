"""The held-out control goals, from finished campaigns' results.csv (no simulation).

Usage: python bench/held_out_goals.py OUT_DIR [OUT_DIR ...] [--json]

Each OUT_DIR is a campaign's output directory (`vo2rig campaign ... --out OUT_DIR`) with
`cascade` and `hinf-paper` on step and multisine (config/campaigns/held-out-goals.yaml and
held-out-goals-lab.yaml). Prints, per campaign and for a family with several film structures
per structure too, each goal's figure beside its target:

- multisine RMSE median <= 0.5 um and p95 <= 1.0 um; largest error p95 <= 2.0 um;
- step steady-state error p95 <= 0.3 um; no point whose steady error exceeds 1 um on a step
  where the commanded current stayed below 95 % of its limit
  (`steady_state_error_unsaturated_max_um`);
- step RMSE better than `hinf-paper` on >= 80 % of the draws (paired; a point not completed
  is worse than any completed one);
- self-sensing: the model chosen on validation never worse than the polynomial there, and at
  most half its minor-loop RMS on >= 70 % of the draws;

and cascade's error budget (`budget`): the RMSE, the self-sensing error and the share of the
error accrued with the current at a limit, over all points and over the worst 5 %.

Quantiles are numpy's linear percentiles over the completed points, as the campaign summary's.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

STRUCTURES = ("preisach", "gpi", "kp", "interacting")  # p_film_model is the index
Row = dict[str, str]


def _num(v: str | None) -> float | None:
    if v is None or v == "":
        return None
    x = float(v)
    return x if math.isfinite(x) else None


def _q(values: Sequence[float], q: float) -> float | None:
    return float(np.percentile(np.asarray(values, dtype=float), q)) if values else None


def _pick(rows: Sequence[Row], experiment: str, controller: str) -> dict[str, Row]:
    return {r["draw_index"]: r for r in rows
            if r["experiment"] == experiment and r["controller"] == controller}


def _values(rows: dict[str, Row], metric: str) -> list[float]:
    out = []
    for r in rows.values():
        v = _num(r.get(metric))
        if r["outcome"] == "completed" and v is not None:
            out.append(v)
    return out


def _better_share(a: dict[str, Row], b: dict[str, Row], metric: str) -> tuple[float | None, int]:
    """Share of the draws both rows have where `a` is strictly better than `b`."""
    def key(r: Row) -> float:
        v = _num(r.get(metric))
        return v if r["outcome"] == "completed" and v is not None else math.inf

    common = sorted(set(a) & set(b))
    wins = sum(1 for d in common if key(a[d]) < key(b[d]))
    return (wins / len(common) if common else None), len(common)


def goals(rows: Sequence[Row]) -> list[dict[str, Any]]:
    """Each goal: name, figure, target, met."""
    ms = _pick(rows, "multisine", "cascade")
    st = _pick(rows, "step", "cascade")
    st_base = _pick(rows, "step", "hinf-paper")
    rmse = _values(ms, "rmse_um")
    largest = _values(ms, "max_error_um")
    steady = _values(st, "steady_state_error_um")
    free = _values(st, "steady_state_error_unsaturated_max_um")
    share, paired = _better_share(st, st_base, "rmse_um")
    cals: dict[str, Row] = {}
    for r in rows:
        cals.setdefault(r["draw_index"], r)
    ratios, worse = [], 0
    for r in cals.values():
        sel = _num(r.get("cal_selected_minor_loop_rms_error_um"))
        poly = _num(r.get("cal_polynomial_minor_loop_rms_error_um"))
        if sel is not None and poly is not None and poly > 0:
            ratios.append(sel / poly)
            worse += sel > poly + 1e-9
    half = sum(1 for x in ratios if x <= 0.5) / len(ratios) if ratios else None

    def goal(name: str, figure: float | None, target: float,
             ok: Callable[[float], bool], n: int, unit: str = "um") -> dict[str, Any]:
        return {"goal": name, "figure": figure, "target": target, "unit": unit, "n": n,
                "met": None if figure is None else bool(ok(figure))}

    def le(t: float) -> Callable[[float], bool]:
        return lambda v: v <= t

    def ge(t: float) -> Callable[[float], bool]:
        return lambda v: v >= t

    return [
        goal("multisine RMSE median", _q(rmse, 50), 0.5, le(0.5), len(rmse)),
        goal("multisine RMSE p95", _q(rmse, 95), 1.0, le(1.0), len(rmse)),
        goal("multisine largest error p95", _q(largest, 95), 2.0, le(2.0), len(largest)),
        goal("step steady-state error p95", _q(steady, 95), 0.3, le(0.3), len(steady)),
        goal("step points with a steady error > 1 um below 95 % of the current limit",
             float(sum(1 for v in free if v > 1.0)), 0.0, le(0.0), len(free), "points"),
        goal("step RMSE better than hinf-paper (paired share)", share, 0.8, ge(0.8), paired,
             "share"),
        goal("chosen self-sensing model worse than the polynomial on validation",
             float(worse), 0.0, le(0.0), len(ratios), "draws"),
        goal("chosen model <= half the polynomial's minor-loop RMS (share)", half, 0.7,
             ge(0.7), len(ratios), "share"),
    ]


def budget(rows: Sequence[Row]) -> list[dict[str, Any]]:
    """Where cascade's error comes from, per experiment: all completed points and the worst
    5 % by the largest error: the RMSE, the self-sensing error (the loop follows the
    self-sensed deflection, so it reaches the tracking error whole), and the share of the
    squared error accrued with the current at a limit (the actuator's term)."""
    out = []
    for exp in ("multisine", "step"):
        pts = [r for r in _pick(rows, exp, "cascade").values() if r["outcome"] == "completed"]
        pts = [r for r in pts if _num(r.get("max_error_um")) is not None]
        if not pts:
            continue
        pts.sort(key=lambda r: _num(r["max_error_um"]) or 0.0)
        worst = pts[int(0.95 * len(pts)):] or pts[-1:]
        for label, group in (("all", pts), ("worst 5 % by largest error", worst)):
            def med(metric: str, g: list[Row] = group) -> float | None:
                return _q([v for r in g if (v := _num(r.get(metric))) is not None], 50)

            def sat_share(r: Row) -> float | None:
                share, sat, tot = (_num(r.get(k)) for k in
                                   ("saturated_share", "rmse_saturated_um", "rmse_um"))
                if share is None or tot is None or tot <= 0:
                    return None
                return share * (sat or 0.0) ** 2 / tot ** 2

            shares = [v for r in group if (v := sat_share(r)) is not None]
            out.append({"experiment": exp, "points": label, "n": len(group),
                        "rmse_um": med("rmse_um"), "max_error_um": med("max_error_um"),
                        "self_sensing_rmse_um": med("self_sensing_rmse_um"),
                        "saturated_error_share": _q(shares, 50),
                        "saturated_share": med("saturated_share")})
    return out


def read(out_dir: Path) -> list[Row]:
    with (out_dir / "results.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def _fmt(g: dict[str, Any]) -> str:
    f = g["figure"]
    if f is None:
        fig = "-"
    elif g["unit"] == "share":
        fig = f"{100 * f:.0f} %"
    elif g["unit"] in ("points", "draws"):
        fig = f"{f:.0f}"
    else:
        fig = f"{f:.2f} um"
    target = (f"{100 * g['target']:.0f} %" if g["unit"] == "share"
              else f"{g['target']:g}" + (" um" if g["unit"] == "um" else ""))
    met = {True: "met", False: "**missed**", None: "-"}[g["met"]]
    return f"| {g['goal']} | {fig} | {target} | {met} | {g['n']} |"


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out_dirs", nargs="+", type=Path, metavar="OUT_DIR")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = ap.parse_args(argv)
    report: dict[str, Any] = {}
    for out in args.out_dirs:
        rows = read(out)
        groups: dict[str, list[Row]] = {"all": rows}
        kinds = {r.get("p_film_model", "") for r in rows} - {""}
        if len(kinds) > 1:
            for k in sorted(kinds, key=float):
                groups[STRUCTURES[int(float(k))]] = [r for r in rows
                                                     if r.get("p_film_model") == k]
        report[str(out)] = {name: {"goals": goals(g), "budget": budget(g)}
                            for name, g in groups.items()}
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    for out, groups in report.items():
        for name, g in groups.items():
            print(f"\n{out}: {name}\n")
            print("| goal | figure | target | | n |")
            print("| --- | --- | --- | --- | --- |")
            for x in g["goals"]:
                print(_fmt(x))
            print("\n| cascade | points | n | RMSE | largest error | self-sensing RMS | "
                  "time at a limit | error at a limit |")
            print("| --- | --- | --- | --- | --- | --- | --- | --- |")
            for b in g["budget"]:
                def f(v: float | None, pct: bool = False) -> str:
                    if v is None:
                        return "-"
                    return f"{100 * v:.0f} %" if pct else f"{v:.2f} um"
                print(f"| {b['experiment']} | {b['points']} | {b['n']} | {f(b['rmse_um'])} | "
                      f"{f(b['max_error_um'])} | {f(b['self_sensing_rmse_um'])} | "
                      f"{f(b['saturated_share'], True)} | "
                      f"{f(b['saturated_error_share'], True)} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
