"""`vo2rig reproduce`: the paper's three experiments x four controllers, beside Tables II-IV.

Every run goes through `simulate` (the daemon's loop on the virtual clock), so
each row has a run record behind it. The paper's numbers are hardware
results; ours come from the simulated rig, whose physics is set from the
paper's Fig. 2-3 and Table I only, never from Tables II-IV.

Beside them, the controllers beyond the paper (`EXTRA_CONTROLLERS`: `cascade`) run the
same experiments at delta = -1, 0 and +1 (the stage's time constant 20, 25, 30 s, heating
and cooling), rows with a `delta` key and the step's overshoot; they carry their own
feedforward, so they run once (`feedforward: "own"`), and the paper's figures keep the
paper's four controllers.

The runs are independent (each its own rig, clock and seed) and so are the figures: with
`workers` > 1 they run in that many processes (forked, as the campaign's local pool), the
results in the same order and identical to a serial run's; `workers=1` runs them here.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import dataclasses
import json
import multiprocessing
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

import yaml

from vo2rig.config.rig import LoadedConfig, RigConfig
from vo2rig.control.config import CASCADE, PAPER_CONTROLLERS
from vo2rig.experiments.progress import NO_PROGRESS, Progress
from vo2rig.experiments.report import report_figure
from vo2rig.experiments.simulate import simulate

EXPERIMENTS = ("step", "multisine", "multisine-noise")
CONTROLLERS = PAPER_CONTROLLERS  # the four deflection controllers, as in Tables II-IV
EXTRA_CONTROLLERS = CASCADE  # beyond the paper: run at each of EXTRA_DELTAS
EXTRA_DELTAS = (-1.0, 0.0, 1.0)
EXTRA_METRICS = {
    "step": ("rmse_um", "steady_state_error_um", "overshoot_um", "max_error_um",
             "effort_sd_ma"),
    "multisine": ("max_error_um", "rmse_um", "effort_sd_ma"),
    "multisine-noise": ("max_error_um", "rmse_um", "effort_sd_ma"),
}
# Which metrics each of the paper's tables reports.
TABLE_METRICS = {
    "step": ("rmse_um", "steady_state_error_um"),
    "multisine": ("max_error_um", "rmse_um", "effort_sd_ma"),
    "multisine-noise": ("max_error_um", "rmse_um", "effort_sd_ma"),
}
PAPER_KEYS = {"step": "step", "multisine": "multisine", "multisine-noise": "multisine_noise"}
PAPER_METRIC = {"effort_sd_ma": "effort_sd_mA"}
QUICK = {  # shortened experiments for tests: same shapes, a fraction of the time
    "step": {"hold_s": 5.0, "initial_s": 20.0, "settle_s": 2.0},
    "multisine": {"duration_s": 100.0, "initial_s": 30.0},
    "multisine-noise": {"duration_s": 100.0, "initial_s": 30.0},
}


def paper_results(reference_yaml: Path | None) -> dict[str, Any]:
    if reference_yaml is None or not reference_yaml.exists():
        return {}
    return (yaml.safe_load(reference_yaml.read_text()) or {}).get("results", {})


def _with_feedforward(loaded: LoadedConfig, enabled: bool) -> LoadedConfig:
    rig: RigConfig = loaded.rig
    ff = dataclasses.replace(rig.control.feedforward, enabled=enabled)
    control = dataclasses.replace(rig.control, feedforward=ff)
    return dataclasses.replace(loaded, rig=dataclasses.replace(rig, control=control))


@contextlib.contextmanager
def _mapper(workers: int, tasks: int) -> Iterator[Callable[..., Iterable[Any]]]:
    """`map` over at most `workers` processes (results in the tasks' order), or here when
    one is enough; on an exception or an interrupt the tasks not started are dropped."""
    workers = min(workers, tasks)
    if workers <= 1:
        yield map
        return
    ex = cf.ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("fork"))
    try:
        yield ex.map
    finally:
        ex.shutdown(wait=True, cancel_futures=True)


def _run(task: tuple[LoadedConfig, str, str, dict[str, Any]]) -> dict[str, Any]:
    """One run of the reproduction (in a worker process or here): its summary."""
    cfg, exp, ctrl, kwargs = task
    return simulate(cfg, exp, ctrl, **kwargs).summary()


def reproduce(loaded: LoadedConfig, out: Path, *, quick: bool = False, seed: int = 1,
              feedforward_off_too: bool = True, reference_yaml: Path | None = None,
              extra: bool = True, progress: Progress = NO_PROGRESS,
              workers: int = 1) -> dict[str, Any]:
    runs_dir = out / "runs"
    variants = [("on", True)] + ([("off", False)] if feedforward_off_too else [])
    rows: list[dict[str, Any]] = []
    paper_runs = [(ff_label, _with_feedforward(loaded, ff), exp, ctrl)
                  for ff_label, ff in variants for exp in EXPERIMENTS for ctrl in CONTROLLERS]
    extra_runs = [(exp, ctrl, delta) for exp in EXPERIMENTS for ctrl in EXTRA_CONTROLLERS
                  for delta in EXTRA_DELTAS] if extra else []
    tasks = [(cfg, exp, ctrl, {"seed": seed, "runs_dir": str(runs_dir),
                               "overrides": QUICK[exp] if quick else None})
             for _, cfg, exp, ctrl in paper_runs]
    tasks += [(loaded, exp, ctrl, {"seed": seed, "delta": delta, "runs_dir": str(runs_dir),
                                   "overrides": QUICK[exp] if quick else None})
              for exp, ctrl, delta in extra_runs]
    progress.phase("reproduce", len(paper_runs), "run")
    with _mapper(workers, len(tasks)) as run_all:
        summaries = iter(run_all(_run, tasks))  # the paper's runs, then the extra ones
        for (ff_label, _, exp, ctrl), s in zip(paper_runs, summaries, strict=False):
            metrics = {k: v for k, v in s["metrics"].items() if k != "overshoot_um"}
            rows.append({"experiment": exp, "controller": ctrl, "feedforward": ff_label,
                         "outcome": s["outcome"], "run_dir": s["run_dir"],
                         "ticks": s["ticks"], **metrics})
            progress.advance(len(rows), f"{exp} {ctrl} feedforward {ff_label}: "
                             f"{s['outcome']}")
        progress.end()
        for (exp, ctrl, delta), s in zip(extra_runs, summaries, strict=True):
            rows.append({"experiment": exp, "controller": ctrl, "feedforward": "own",
                         "delta": delta, "outcome": s["outcome"],
                         "run_dir": s["run_dir"], "ticks": s["ticks"], **s["metrics"]})
    paper = paper_results(reference_yaml)
    return {"quick": quick, "seed": seed, "rows": rows, "paper": paper,
            "improvement_vs_pid_percent": improvements(rows)}


def improvements(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """(PID - controller) / PID * 100 for each table metric: positive means better than PID."""
    out = []
    index = {(r["experiment"], r["controller"], r["feedforward"]): r for r in rows
             if "delta" not in r}
    for (exp, ctrl, ff), r in index.items():
        pid = index.get((exp, "pid", ff))
        if ctrl == "pid" or pid is None:
            continue
        entry: dict[str, Any] = {"experiment": exp, "controller": ctrl, "feedforward": ff}
        for m in TABLE_METRICS[exp]:
            a, b = pid.get(m), r.get(m)
            entry[m] = None if a in (None, 0) or b is None else 100.0 * (a - b) / a
        out.append(entry)
    return out


def paper_improvements(paper: dict[str, Any]) -> dict[str, dict[str, float]]:
    out: dict[str, dict[str, float]] = {}
    for exp, key in PAPER_KEYS.items():
        table = paper.get(key) or {}
        pid, hinf = table.get("PID"), table.get("Hinf")
        if not pid or not hinf:
            continue
        out[exp] = {m: 100.0 * (pid[k] - hinf[k]) / pid[k]
                    for m in TABLE_METRICS[exp]
                    if (k := PAPER_METRIC.get(m, m)) in pid and k in hinf}
    return out


def _f(x: float | None, spec: str = ".2f") -> str:
    return "-" if x is None else format(x, spec)


def markdown_table(result: dict[str, Any], feedforward: str = "on") -> str:
    paper = result["paper"]
    paper_imp = paper_improvements(paper)
    imp = {(e["experiment"], e["controller"]): e for e in result["improvement_vs_pid_percent"]
           if e["feedforward"] == feedforward}
    lines = []
    for exp in EXPERIMENTS:
        metrics = TABLE_METRICS[exp]
        head = " | ".join(metrics)
        lines.append(f"**{exp}** (feedforward {feedforward})\n")
        lines.append(f"| controller | {head} | vs PID (%) |")
        lines.append("|---" * (len(metrics) + 2) + "|")
        for label, key, vals in _paper_rows(paper.get(PAPER_KEYS[exp]) or {}, metrics):
            extra = ""
            if key == "Hinf" and exp in paper_imp:
                extra = ", ".join(f"{_f(v, '+.0f')}" for v in paper_imp[exp].values())
            lines.append(f"| {label} | {vals} | {extra} |")
        for r in result["rows"]:
            if r["experiment"] != exp or r["feedforward"] != feedforward:
                continue
            vals = " | ".join(_f(r.get(m)) for m in metrics)
            e = imp.get((exp, r["controller"]))
            extra = ", ".join(_f(e[m], "+.0f") for m in metrics) if e else ""
            outcome = "" if r["outcome"] == "completed" else f" ({r['outcome']})"
            lines.append(f"| sim {r['controller']}{outcome} | {vals} | {extra} |")
        lines.append("")
    return "\n".join(lines)


def _paper_rows(table: dict[str, Any], metrics: Sequence[str]
                ) -> Iterator[tuple[str, str, str]]:
    """(label, key, the metrics' cells) of the paper's PID and robust rows in `table`."""
    for label, key in (("paper PID", "PID"), ("paper robust (Eq. 11)", "Hinf")):
        if key in table:
            yield label, key, " | ".join(_f(table[key].get(PAPER_METRIC.get(m, m)))
                                         for m in metrics)


def extra_table(result: dict[str, Any]) -> str:
    """The controllers beyond the paper at each delta, beside the paper's PID and robust."""
    rows = [r for r in result["rows"] if "delta" in r]
    if not rows:
        return ""
    paper = result["paper"]
    nominal = {(r["experiment"], r["controller"]): r for r in result["rows"]
               if "delta" not in r and r["feedforward"] == "on"}
    lines = []
    for exp in EXPERIMENTS:
        metrics = EXTRA_METRICS[exp]
        lines.append(f"**{exp}**, controllers beyond the paper, at delta -1 / 0 / +1\n")
        lines.append(f"| controller | delta | {' | '.join(metrics)} |")
        lines.append("|---" * (len(metrics) + 2) + "|")
        for label, _, vals in _paper_rows(paper.get(PAPER_KEYS[exp]) or {}, metrics):
            lines.append(f"| {label} | | {vals} |")
        for ctrl in ("pid", "hinf-integral"):
            r = nominal.get((exp, ctrl))
            if r is not None:
                vals = " | ".join(_f(r.get(m)) for m in metrics)
                lines.append(f"| sim {ctrl} (feedforward on) | 0 | {vals} |")
        for r in rows:
            if r["experiment"] != exp:
                continue
            vals = " | ".join(_f(r.get(m)) for m in metrics)
            outcome = "" if r["outcome"] == "completed" else f" ({r['outcome']})"
            lines.append(f"| sim {r['controller']}{outcome} | {r['delta']:+g} | {vals} |")
        lines.append("")
    return "\n".join(lines)


# The paper's comparison (Fig. 6-12): PID against its robust controller, Eq. (11)
PAPER_PAIR = ("pid", "hinf-paper")
# ours, each against the same PID: the H-infinity laws synthesised here
OWN_SYNTHESES = ("pid", "hinf", "hinf-integral")


def figure_plan(rows: list[dict[str, Any]]) -> dict[str, tuple[str, tuple[str, ...], str, str]]:
    """The reproduction's figures: name -> (experiment, controllers, feedforward, title).

    One figure per comparison: for each experiment the paper's (PID against Eq. 11, with
    the feedforward as the paper ran it), the same pair with the feedforward off (Eq. 11
    alone, as printed), and the controllers synthesised here against the same PID; a
    figure is planned only when its runs are in `rows`."""
    have = {(r["experiment"], r["controller"], r["feedforward"]) for r in rows
            if "delta" not in r}
    plan: dict[str, tuple[str, tuple[str, ...], str, str]] = {}
    for exp in EXPERIMENTS:
        for suffix, controllers, ff, what in (
                ("", PAPER_PAIR, "on", "PID against the robust controller, Eq. (11), as in "
                                      "the paper, feedforward on"),
                ("-feedforward-off", PAPER_PAIR, "off", "PID against Eq. (11) alone, "
                                                        "feedforward off"),
                ("-synthesised", OWN_SYNTHESES, "on", "PID against the H-infinity laws "
                                                      "synthesised here, feedforward on")):
            if all((exp, c, ff) in have for c in controllers):
                plan[f"{exp}{suffix}"] = (exp, controllers, ff,
                                          f"{exp} on the simulated rig: {what}")
    return plan


def _draw(task: tuple[list[Path], Path, str]) -> str:
    """One figure (in a worker process or here): the file written, or why none was."""
    dirs, png, title = task
    try:
        report_figure(dirs, png, title=title)
    except ImportError:
        return "matplotlib not installed: no figure"
    return str(png)


def write_outputs(result: dict[str, Any], out: Path, figures: bool = True,
                  workers: int = 1) -> dict[str, str]:
    """The tables (table.json, table.md) and, unless not `figures`, the figures of
    `figure_plan` (<name>.png) in `out`, drawn in up to `workers` processes; name -> the
    file written."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "table.json").write_text(json.dumps(result, indent=2))
    md = markdown_table(result, "on")
    if any(r["feedforward"] == "off" for r in result["rows"]):
        md += "\n" + markdown_table(result, "off")
    extra = extra_table(result)
    if extra:
        md += "\n" + extra
    (out / "table.md").write_text(md)
    files = {"table_json": str(out / "table.json"), "table_md": str(out / "table.md")}
    plan = figure_plan(result["rows"]) if figures else {}
    tasks = []
    for name, (exp, controllers, feedforward, title) in plan.items():
        # the noise runs overlaid on the same controllers without noise (the paper's Fig. 12)
        shown = (exp, "multisine") if exp == "multisine-noise" else (exp,)
        dirs = [Path(r["run_dir"]) for ctrl in controllers for e in shown
                for r in result["rows"] if r["experiment"] == e and r["controller"] == ctrl
                and r["feedforward"] == feedforward and "delta" not in r]
        tasks.append((dirs, out / f"{name}.png", title))
    with _mapper(workers, len(tasks)) as draw_all:
        files.update(zip(plan, draw_all(_draw, tasks), strict=True))
    return files
