"""What the live view shows before and beside a run, computed here and served to the page.

- `experiment_profile`: a definition's duration and peak, from the program it runs (the same
  program the daemon would run, sampled at the loop period or finer), whether a start
  asks for confirmation (`web.confirm_longer_than_s`, `web.confirm_above_C`), and the share
  of its scored time the current it needs would sit at a limit, with the warning `vo2rig
  start` gives (`vo2rig.experiments.reach`);
- `request_table`: which command each daemon state accepts, from the loop's own state table
  (`vo2rig.loop.cycle.REQUESTS`), so the page never carries a copy of it;
- `controller_descriptions`: each controller's description, from its saved file where it has
  one (`provenance.method`), else what the rig config builds it from;
- `recommendation`: the experiment file's recommended controller and the results it cites;
- `metrics_note`: why a run's metrics are blank, when they are.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from vo2rig.config.builtin import find_in
from vo2rig.config.files import read_yaml
from vo2rig.config.schema import ConfigError
from vo2rig.experiments.controllers import CONTROLLERS
from vo2rig.experiments.definitions import KINDS
from vo2rig.experiments.reach import warning_text
from vo2rig.loop.cycle import REQUESTS, STATES

MAX_SAMPLES = 20_000  # reference evaluations per profile (a day at 8 Hz is 691 200 ticks)

# Controllers built from the rig config (no file of their own) and what they are.
BUILT_IN = {
    "pid": "Parallel PID on the self-sensed deflection, with derivative filter and "
           "anti-windup; gains control.pid of the rig config (the paper's Sec. V baseline).",
    "hinf-paper": "The paper's H-infinity controller of Eq. (11), as printed, discretised at "
                  "the loop period (control.hinf_paper of the rig config).",
    "temperature-pid": "PID on the RTD temperature plus the inverse static Peltier map as "
                       "feedforward (the paper's DAQ mode 1; temperature_control of the rig "
                       "config): the calibration sweeps.",
    "open-loop": "No feedback: the program is the Peltier current (system identification).",
}


def request_table() -> dict[str, Any]:
    """{"states": [...], "requests": {command: {state: null (accepted) | refusal message}}}."""
    requests = {cmd: {state: None if rule is None else rule[1] for state, rule in row.items()}
                for cmd, row in REQUESTS.items()}
    return {"states": list(STATES), "requests": requests}


def _peak_temperature(peak_um: float, curve: tuple[Sequence[float], Sequence[float]] | None
                      ) -> float | None:
    """The temperature the calibration's branch-average curve gives for `peak_um`."""
    if curve is None:
        return None
    d, t = np.asarray(curve[0], dtype=float), np.asarray(curve[1], dtype=float)
    if len(d) < 2:
        return None
    order = np.argsort(d)
    return float(np.interp(peak_um, d[order], t[order]))


def experiment_profile(experiment: Any, period_s: float, confirm_longer_than_s: float,
                       confirm_above_C: float,
                       curve: tuple[Sequence[float], Sequence[float]] | None = None,
                       reach: Any = None) -> dict[str, Any]:
    """Duration, peak reference and peak temperature of `experiment` (an `Experiment`), the
    confirmation question a start asks ("" for none), and with `reach` (a
    `vo2rig.experiments.reach.RigReach`) the predicted saturation and its warnings."""
    program = KINDS[experiment.kind].program(experiment.params, period_s, None)
    duration = float(program.duration_s)
    n = min(MAX_SAMPLES, int(duration / period_s) + 1)
    times = [duration * k / max(1, n - 1) for k in range(n)]
    # a piecewise program's corners, where its extremes are
    times += [float(k[0]) for k in getattr(program, "knots", ()) if 0 <= k[0] <= duration]
    refs = [v for v in (program.reference(t) for t in times) if math.isfinite(v)]
    mode = program.mode
    unit = {"deflection": "um", "temperature": "C", "current": "A"}[mode]
    peak = max(refs, key=abs if mode == "current" else float) if refs else None
    peak_c: float | None = None
    peak_c_from = ""
    if mode == "temperature":
        peak_c, peak_c_from = peak, "the temperature reference"
    elif mode == "deflection" and peak is not None:
        peak_c = _peak_temperature(peak, curve)
        peak_c_from = ("the calibration's branch-average curve at the peak deflection"
                       if peak_c is not None else "unknown: no calibration (model file) yet")
    else:
        peak_c_from = "not predicted: an open-loop current program"
    long = duration > confirm_longer_than_s
    hot = peak_c is not None and peak_c > confirm_above_C
    confirm = ""
    if long or hot:
        confirm = f"Start {experiment.name}? It runs for {clock(duration)} (h:mm:ss)"
        if long:
            confirm += f", longer than {clock(confirm_longer_than_s)}"
        if hot:
            confirm += f", and heats to {peak_c:.0f} C (above {confirm_above_C:g} C)"
        confirm += "."
    saturation, warnings = None, []
    if reach is not None:
        try:
            p = reach.predict(experiment)
        except (ValueError, ArithmeticError) as exc:  # advice only: the profile still shows
            p, warnings = None, [f"{experiment.name}: the current it needs was not predicted: "
                                 f"{exc}"]
        if p is not None:
            saturation = p.as_dict()
            w = warning_text(p, reach.warn_share)
            warnings = [w] if w else []
    return {"duration_s": duration, "mode": mode, "peak_reference": peak,
            "peak_unit": unit, "peak_C": peak_c, "peak_C_from": peak_c_from,
            "confirm": confirm, "saturation": saturation, "warnings": warnings}


def clock(s: float) -> str:
    """Seconds as h:mm:ss (m:ss under an hour), as the page prints times."""
    s = max(0, round(s))
    h, m, r = s // 3600, (s % 3600) // 60, s % 60
    return f"{h}:{m:02d}:{r:02d}" if h else f"{m}:{r:02d}"


def recommendation(experiment: Any) -> dict[str, str] | None:
    """{"controller", "source"}: the file's recommendation, or its only controller."""
    if experiment.recommended_controller:
        return {"controller": experiment.recommended_controller,
                "source": " ".join(experiment.recommended_source.split())}
    if len(experiment.controllers) == 1:
        return {"controller": experiment.controllers[0],
                "source": "the only controller this experiment runs with"}
    return None


def controller_descriptions(controller_dirs: Sequence[Path]) -> dict[str, dict[str, str]]:
    """{name: {"description", "source"}} for every controller of the registry."""
    out: dict[str, dict[str, str]] = {}
    for name in CONTROLLERS:
        path = find_in(tuple(controller_dirs), f"{name}.yaml")
        if path is not None:
            try:
                data, _ = read_yaml(path)
            except ConfigError as exc:
                out[name] = {"description": f"unreadable: {exc}", "source": str(path)}
                continue
            prov = data.get("provenance") if isinstance(data, dict) else None
            method = prov.get("method") if isinstance(prov, dict) else None
            created = prov.get("created_utc") if isinstance(prov, dict) else None
            text = str(method) if method else "a saved controller (its file names no method)"
            if created:
                text += f"; designed {created}"
            out[name] = {"description": text, "source": str(path)}
        elif name in BUILT_IN:
            out[name] = {"description": BUILT_IN[name], "source": "the rig config"}
        else:
            out[name] = {"description": f"no saved file yet: `vo2rig design --controller "
                         f"{name}` makes it", "source": ""}
    return out


def metrics_note(metrics: Any, outcome: str | None, period_s: float | None) -> str | None:
    """Why a run's metrics are blank (None when they are not, or it is still running)."""
    if outcome is None:
        return None
    if not isinstance(metrics, dict) or not metrics:
        return {"faulted": "no metrics: the run faulted, nothing was scored",
                "aborted": "no metrics: the run was aborted"}.get(
            outcome, "no metrics: this kind of experiment is recorded, not scored")
    blank = sorted(k for k, v in metrics.items()
                   if v is None or (isinstance(v, float) and not math.isfinite(v)))
    if not blank:
        return None
    scored_from = metrics.get("scored_from_s")
    ticks = metrics.get("ticks")
    if isinstance(scored_from, int | float) and isinstance(ticks, int) and period_s:
        ran = ticks * period_s
        if ran <= scored_from + 1e-9:
            return (f"run {outcome} after {ran:.1f} s, before its scored window (from "
                    f"{scored_from:g} s): nothing to score")
    if outcome != "completed":
        return (f"{', '.join(blank)} blank: the run {outcome} before what they measure "
                "(e.g. the end of a hold) was reached")
    return f"{', '.join(blank)} blank: not defined for this run"
