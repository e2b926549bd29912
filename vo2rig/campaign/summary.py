"""A campaign's table, summary and figures, from its finished points.

`results.csv` (schema in `results.schema.json`, `COLUMNS` here): one row per point, in the
campaign's order (draw, noise seed, experiment, controller). Floats are written as Python's
shortest round-trip repr, so the file is byte-identical for identical results; empty cells
are missing values (a metric of a run that did not complete, steady-state error of a
multisine).

Summary, per experiment, controller and metric, over the completed points whose value is
finite: n, median, p90, p95, worst (largest: every metric is lower-is-better), mean; per
experiment and controller the outcome counts and `unbounded` (completed, but max error above
the campaign's `unbounded_error_um`); and, against the baseline controller on the same
(draw, noise seed): the paired difference controller - baseline, its median, p5 and p95,
and the share of pairs where the controller is better (difference < 0), over the pairs
where both completed (`vs_baseline`).

Against each of the campaign's `baselines` (`vs`, e.g. pid and hinf-paper): the same
differences, and `better_share_of_draws`: over every (draw, noise seed) whose calibration
succeeded, the share where the controller is strictly better, a run that did not complete
or is unbounded counting as worse than any bounded one (so a fault never counts as a win,
and a draw neither completed is not a win either). That is the "better on at least 95 % of
the same draws" of issue 17.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from vo2rig.campaign.points import (
    CALIBRATION_FIGURES,
    CALIBRATION_LABELS,
    METRICS,
    PARAM_PREFIX,
    PER_DRAW_DESIGN,
    SATURATION_METRICS,
)
from vo2rig.campaign.spec import Campaign
from vo2rig.plant.family import BY_NAME, PARAMETERS

RESULTS_FORMAT_VERSION = 5  # results.schema.json's format_version (CHANGELOG.md)
BASE_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("point", "string", "point id: draw index:noise seed:experiment:controller"),
    ("draw_index", "integer", "the draw's index in its seed set"),
    ("draw_seed", "integer", "the family seed the draw comes from"),
    ("seed_set", "string", "design or held-out (empty for a plain seed)"),
    ("noise_seed", "integer", "seed of the sensor noise and the actuation noise"),
    ("experiment", "string", "experiment name (config/experiments)"),
    ("controller", "string", "controller name"),
    ("outcome", "string", "completed, faulted, stopped, refused (the rig refused the run), "
     "calibration-failed, design-failed (cascade: its per-draw design failed), error"),
    ("fault_code", "string", "the safety layer's fault code when faulted"),
    ("message", "string", "fault, refusal or calibration message"),
    ("unbounded", "boolean", "completed but max_error_um above the campaign's "
     "unbounded_error_um (or a non-finite metric)"),
    ("ticks", "integer", "recorded ticks"),
    ("rmse_um", "number", "RMS tracking error, PSD deflection, scored part (um)"),
    ("max_error_um", "number", "largest absolute tracking error (um)"),
    ("steady_state_error_um", "number", "steps only: mean |mean error| over the last settle_s"),
    ("effort_sd_ma", "number", "SD of the controller's own output (mA)"),
    ("self_sensing_rmse_um", "number", "RMS of self-sensed minus PSD deflection (um)"),
    ("saturated_share", "number", "share of the scored ticks with the commanded current "
     "within control.saturation.margin_A of a current limit"),
    ("rmse_saturated_um", "number", "RMS tracking error over those ticks (um; empty: none)"),
    ("rmse_unsaturated_um", "number", "RMS tracking error over the other scored ticks (um)"),
    ("steady_state_error_unsaturated_max_um", "number", "steps only: the largest |mean error| "
     "over a step's last settle_s among the steps whose commanded current stayed below 95 % "
     "of its limit there (um; empty: every step came that close to a limit)"),
    ("cal_ok", "boolean", "the draw's calibration succeeded"),
    ("cal_peak_C", "number", "calibration: the cycles' peak temperature, 85 C or lower on a "
     "stage that cannot hold it (`calibration.adapt_peak`); empty when it failed"),
    ("cal_max_error_um", "number", "calibration: polynomial model's max error, major loop"),
    ("cal_hysteresis_max_error_um", "number", "calibration: Preisach model's max error"),
    ("cal_hysteresis_rms_error_um", "number", "calibration: Preisach model's RMS error"),
    ("cal_polynomial_minor_loop_rms_error_um", "number",
     "calibration: polynomial model's RMS error on the minor loops (validation, not fitted)"),
    ("cal_polynomial_minor_loop_max_error_um", "number",
     "calibration: polynomial model's max error on the minor loops"),
    ("cal_hysteresis_minor_loop_rms_error_um", "number",
     "calibration: Preisach model's RMS error on the minor loops (validation, not fitted)"),
    ("cal_hysteresis_minor_loop_max_error_um", "number",
     "calibration: Preisach model's max error on the minor loops"),
    ("cal_selected_minor_loop_rms_error_um", "number",
     "calibration: the self-sensing model chosen on validation, its RMS error on the minor "
     "loops (um)"),
    ("cal_selected_minor_loop_max_error_um", "number",
     "calibration: the chosen model's max error on the minor loops (um)"),
    ("cal_selected_model", "string", "calibration: which self-sensing model won on "
     "validation (polynomial, preisach_assumed, preisach_fitted, preisach_fitted_t)"),
    ("design_outer_ki", "number", "controllers designed per draw (cascade): the outer gain "
     "chosen"),
    ("design_robust_stability_bound", "number", "cascade: the design's small-gain bound over "
     "the uncertainty it claims (< 1: robustly stable)"),
)
COLUMNS = (*(c[0] for c in BASE_COLUMNS), *(PARAM_PREFIX + p.name for p in PARAMETERS))
QUANTILES = (("median", 50.0), ("p90", 90.0), ("p95", 95.0))


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ""
    return str(v)


def table_rows(campaign: Campaign, rows: Mapping[str, dict[str, Any]],
               cals: Mapping[int, dict[str, Any]],
               designs: Mapping[int, dict[str, Any]] | None = None) -> list[dict[str, Any]]:
    """The finished points as table rows (campaign order), with draw parameters and figures."""
    out = []
    draws: dict[int, dict[str, float]] = {}
    limit = campaign.spec.unbounded_error_um
    for p in campaign.points():
        row = rows.get(p.id)
        if row is None:
            continue
        if p.index not in draws:
            draws[p.index] = dict(campaign.family.draw(campaign.seed, p.index).values)
        cal = cals.get(p.index, {})
        figs = cal.get("figures") or {}
        dfigs = ((designs or {}).get(p.index, {}).get("figures") or {}
                 if p.controller in PER_DRAW_DESIGN else {})
        completed = row["outcome"] == "completed"
        mx = row.get("max_error_um")
        unbounded = completed and (mx is None or mx > limit
                                   or any(row.get(m) is None for m in METRICS
                                          if m != "steady_state_error_um"))
        full = {
            "point": p.id, "draw_index": p.index, "draw_seed": campaign.seed,
            "seed_set": campaign.seed_set, "noise_seed": p.noise_seed,
            "experiment": p.experiment, "controller": p.controller,
            "outcome": row["outcome"], "fault_code": row.get("fault_code"),
            "message": row.get("message"), "unbounded": unbounded, "ticks": row.get("ticks"),
            **{m: row.get(m) for m in (*METRICS, *SATURATION_METRICS)},
            "cal_ok": bool(cal.get("ok")),
            **{f"cal_{k.replace('hysteresis_model', 'hysteresis')}": figs.get(k)
               for k in (*CALIBRATION_FIGURES, *CALIBRATION_LABELS)},
            "design_outer_ki": dfigs.get("outer_ki"),
            "design_robust_stability_bound": dfigs.get("robust_stability_bound"),
            **{PARAM_PREFIX + k: v for k, v in draws[p.index].items()},
        }
        out.append(full)
    return out


def write_csv(rows: list[dict[str, Any]]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for r in rows:
        w.writerow([_cell(r.get(c)) for c in COLUMNS])
    return buf.getvalue()


def schema() -> dict[str, Any]:
    cols = [{"name": n, "type": t, "description": d} for n, t, d in BASE_COLUMNS]
    cols += [{"name": PARAM_PREFIX + p.name, "type": "number",
              "description": f"draw parameter: {p.doc}"} for p in PARAMETERS]
    return {"format": "vo2rig-campaign-results", "format_version": RESULTS_FORMAT_VERSION,
            "columns": cols}


def _stats(values: list[float]) -> dict[str, Any]:
    if not values:
        return {"n": 0, "median": None, "p90": None, "p95": None, "worst": None, "mean": None}
    a = np.asarray(values, dtype=float)
    out: dict[str, Any] = {"n": len(values)}
    for label, q in QUANTILES:
        out[label] = float(np.percentile(a, q))
    out["worst"] = float(np.max(a))
    out["mean"] = float(np.mean(a))
    return out


def _key(r: dict[str, Any] | None, m: str) -> float:
    """A point's metric for the paired shares: +inf when it did not complete, is unbounded or
    has none."""
    if r is None or r["outcome"] != "completed" or r["unbounded"] or r.get(m) is None:
        return math.inf
    return float(r[m])


def _paired(ok: list[dict[str, Any]], base_rows: dict[tuple[int, int], dict[str, Any]],
            m: str) -> dict[str, Any]:
    """Controller - baseline over the pairs where both completed."""
    diffs = []
    for r in ok:
        b = base_rows.get((r["draw_index"], r["noise_seed"]))
        if (b is not None and b["outcome"] == "completed"
                and r.get(m) is not None and b.get(m) is not None):
            diffs.append(r[m] - b[m])
    if not diffs:
        return {"n": 0}
    a = np.asarray(diffs)
    return {"n": len(diffs), "median": float(np.median(a)),
            "p5": float(np.percentile(a, 5)), "p95": float(np.percentile(a, 95)),
            "better_share": float(np.mean(a < 0))}


def _shares(rs: list[dict[str, Any]], base_rows: dict[tuple[int, int], dict[str, Any]],
            m: str) -> dict[str, Any]:
    """Share of calibrated (draw, noise seed) where the controller is strictly better."""
    pairs = [(r, base_rows.get((r["draw_index"], r["noise_seed"]))) for r in rs if r["cal_ok"]]
    pairs = [(r, b) for r, b in pairs if b is not None]
    wins = sum(1 for r, b in pairs if _key(r, m) < _key(b, m))
    return {"n_draws": len(pairs), "better_draws": wins,
            "better_share_of_draws": wins / len(pairs) if pairs else None}


def summarise(campaign: Campaign, rows: list[dict[str, Any]]) -> dict[str, Any]:
    s = campaign.spec
    base = campaign.baseline
    by: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        by.setdefault((r["experiment"], r["controller"]), []).append(r)
    experiments = []
    for exp in s.experiments:
        metrics = [m for m in METRICS if not (m == "steady_state_error_um"
                                             and all(r.get(m) is None for r in rows
                                                     if r["experiment"] == exp))]
        ctrls = []
        pair_rows = {b: {(r["draw_index"], r["noise_seed"]): r for r in by.get((exp, b), [])}
                     for b in campaign.baselines}
        base_rows = pair_rows[base] if base in pair_rows else {
            (r["draw_index"], r["noise_seed"]): r for r in by.get((exp, base), [])}
        for ctrl in s.controllers:
            rs = by.get((exp, ctrl), [])
            outcomes: dict[str, int] = {}
            for r in rs:
                outcomes[r["outcome"]] = outcomes.get(r["outcome"], 0) + 1
            ok = [r for r in rs if r["outcome"] == "completed"]
            entry: dict[str, Any] = {
                "controller": ctrl, "points": len(rs), "outcomes": dict(sorted(outcomes.items())),
                "not_completed": len(rs) - len(ok),
                "unbounded": sum(1 for r in rs if r["unbounded"]),
                "metrics": {m: _stats([r[m] for r in ok if r.get(m) is not None])
                            for m in metrics},
                # the actuator's share: over the completed points that have the figure
                "saturation": {m: _stats([r[m] for r in ok if r.get(m) is not None])
                               for m in SATURATION_METRICS},
                # steps: points with a steady error above 1 um where the current had room
                "unsaturated_steady_over_1um": sum(
                    1 for r in ok
                    if (r.get("steady_state_error_unsaturated_max_um") or 0.0) > 1.0),
            }
            if ctrl != base:
                entry["vs_baseline"] = {m: _paired(ok, base_rows, m) for m in metrics}
            vs = {b: {m: {**_paired(ok, brs, m), **_shares(rs, brs, m)} for m in metrics}
                  for b, brs in pair_rows.items() if b != ctrl}
            if vs:
                entry["vs"] = vs
            ctrls.append(entry)
        experiments.append({"experiment": exp, "metrics": metrics, "controllers": ctrls})
    return {"campaign": campaign.name, "family": campaign.family.name,
            "seed_set": campaign.seed_set, "seed": campaign.seed, "draws": s.draws,
            "first_draw": s.first_draw, "noise_seeds": list(s.noise_seeds),
            "baseline": base, "baselines": list(campaign.baselines), "points": len(rows),
            "points_expected": len(campaign.points()),
            "unbounded_error_um": s.unbounded_error_um, "experiments": experiments}


def _f(v: Any, spec: str = ".3f") -> str:
    return "-" if v is None else format(v, spec)


def markdown(summary: dict[str, Any]) -> str:
    lines = [f"Campaign `{summary['campaign']}`: family `{summary['family']}`, seed set "
             f"`{summary['seed_set']}`, {summary['draws']} draws, {summary['points']} of "
             f"{summary['points_expected']} points; paired differences vs "
             f"`{summary['baseline']}` (negative: better).", ""]
    for e in summary["experiments"]:
        lines.append(f"**{e['experiment']}**")
        lines.append("")
        lines.append("| controller | metric | median | p90 | p95 | worst | not completed | "
                     "unbounded | vs baseline: median diff | better share |")
        lines.append("|---" * 10 + "|")
        for c in e["controllers"]:
            for i, m in enumerate(e["metrics"]):
                st = c["metrics"][m]
                vb = c.get("vs_baseline", {}).get(m, {})
                share = vb.get("better_share")
                lines.append(
                    f"| {c['controller'] if i == 0 else ''} | {m} | {_f(st['median'])} | "
                    f"{_f(st['p90'])} | {_f(st['p95'])} | {_f(st['worst'])} | "
                    f"{c['not_completed'] if i == 0 else ''} | "
                    f"{c['unbounded'] if i == 0 else ''} | {_f(vb.get('median'), '+.3f')} | "
                    f"{'-' if share is None else f'{100 * share:.0f} %'} |")
        lines.append("")
        sat = [c for c in e["controllers"] if c.get("saturation", {}).get(
            "saturated_share", {}).get("n")]
        if sat:
            lines.append(f"Current at a limit, {e['experiment']}: share of the scored time "
                         "(median, p95), and the RMS error while saturated and while not "
                         "(medians over the points that have them): a better law can remove "
                         "only the second")
            lines.append("")
            lines.append("| controller | saturated share median | p95 | rmse_saturated_um | "
                         "rmse_unsaturated_um |")
            lines.append("|---" * 5 + "|")
            for c in sat:
                st = c["saturation"]
                lines.append(f"| {c['controller']} | "
                             f"{100 * st['saturated_share']['median']:.1f} % | "
                             f"{100 * st['saturated_share']['p95']:.1f} % | "
                             f"{_f(st['rmse_saturated_um']['median'])} | "
                             f"{_f(st['rmse_unsaturated_um']['median'])} |")
            lines.append("")
            free = [c for c in sat if c["saturation"].get(
                "steady_state_error_unsaturated_max_um", {}).get("n")]
            if free:
                lines.append("Steady-state error of the steps whose current stayed below 95 % "
                             "of its limit (the largest per point): a steady error the "
                             "actuator had room to remove")
                lines.append("")
                lines.append("| controller | median | p95 | worst | points above 1 um |")
                lines.append("|---" * 5 + "|")
                for c in free:
                    st = c["saturation"]["steady_state_error_unsaturated_max_um"]
                    lines.append(f"| {c['controller']} | {_f(st['median'])} | "
                                 f"{_f(st['p95'])} | {_f(st['worst'])} | "
                                 f"{c['unsaturated_steady_over_1um']} |")
                lines.append("")
        paired = [(c, b, v) for c in e["controllers"] for b, v in c.get("vs", {}).items()]
        if paired and len(summary.get("baselines", [])) > 1:
            lines.append(f"Paired, {e['experiment']}: share of the calibrated draws where the "
                         "controller is strictly better (a run not completed or unbounded "
                         "is worse than any bounded one), and the median difference where "
                         "both completed")
            lines.append("")
            lines.append("| controller | vs | " + " | ".join(e["metrics"]) + " |")
            lines.append("|---" * (2 + len(e["metrics"])) + "|")
            for c, b, v in paired:
                cells = []
                for m in e["metrics"]:
                    sh = v[m].get("better_share_of_draws")
                    cells.append("-" if sh is None else
                                 f"{100 * sh:.0f} % ({_f(v[m].get('median'), '+.2f')})")
                lines.append(f"| {c['controller']} | {b} | " + " | ".join(cells) + " |")
            lines.append("")
    return "\n".join(lines)


def write_outputs(campaign: Campaign, out: Path, rows: Mapping[str, dict[str, Any]],
                  cals: Mapping[int, dict[str, Any]], figures: bool = True,
                  designs: Mapping[int, dict[str, Any]] | None = None) -> dict[str, Any]:
    table = table_rows(campaign, rows, cals, designs)
    (out / "results.csv").write_text(write_csv(table))
    (out / "results.schema.json").write_text(json.dumps(schema(), indent=2) + "\n")
    summary = summarise(campaign, table)
    (out / "summary.json").write_text(json.dumps(summary, indent=2, sort_keys=True) + "\n")
    (out / "summary.md").write_text(markdown(summary) + "\n")
    if figures:
        try:
            from vo2rig.campaign.figures import write_figures
        except ImportError:  # matplotlib is the optional `plot` extra
            pass
        else:
            write_figures(campaign, table, out / "figures")
    return summary


def varying_parameters(campaign: Campaign) -> list[str]:
    return [n for n in campaign.family.varying() if n in BY_NAME]
