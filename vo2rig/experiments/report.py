"""Figures like the paper's from run records (`vo2rig report`, `vo2rig reproduce`).

Deflection runs (Fig. 6-12 of the paper): the PSD's deflection and the self-sensed one
beside it (Fig. 6(a)/(b)), each against the reference; the tracking error over the scored
part only, its axis scaled to that part; the Peltier input (the applied current, including
any injected noise, with the controller's own output for noise runs: Fig. 11(b)); the error
spectrum of the scored part (Fig. 12), noise and no-noise runs overlaid when both are given.
The unscored pre-hold is shaded where the whole run is drawn. Temperature runs are drawn and
scored in °C (the RTD against the reference). Every overlaid run gets its own entry, with its
RMSE, in one legend for the whole figure, below the panels, outside the data.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from vo2rig.config.schema import ConfigError
from vo2rig.experiments.metrics import spectrum
from vo2rig.recording import RunData, load_run

UNIT_LABEL = {"um": "µm", "C": "°C", "A": "A"}
_MEASURED = {"deflection": "deflection_actual_um", "temperature": "temperature_C"}


def _mode(run: RunData) -> str:
    return str(run.meta.get("mode") or "deflection")


def _scored_from(run: RunData) -> float:
    if run.metrics and "scored_from_s" in run.metrics:
        return float(run.metrics["scored_from_s"])
    params = (run.meta.get("experiment") or {}).get("params") or {}
    return float(params.get("initial_s", 0.0) or 0.0)


def _noise(run: RunData) -> bool:
    return bool(len(run) and np.any(run["noise_A"] != 0.0))


def run_labels(runs: Sequence[RunData]) -> list[str]:
    """One distinct legend entry per run: the controller, then what tells equal ones apart
    (noise, feedforward off, the run id)."""
    base = []
    for run in runs:
        ctrl = (run.meta.get("controller") or {}).get("name") or run.path.name
        extras = []
        if _noise(run):
            extras.append("noise")
        resolved = ((run.meta.get("config") or {}).get("resolved") or {})
        ff = ((resolved.get("control") or {}).get("feedforward") or {}).get("enabled")
        if ff is False and _mode(run) == "deflection":
            extras.append("ff off")
        base.append(f"{ctrl} ({', '.join(extras)})" if extras else str(ctrl))
    out = []
    for label, run in zip(base, runs, strict=True):
        out.append(label if base.count(label) == 1 else f"{label} {run.path.name}")
    return out


def build_report_figure(runs: Sequence[RunData], title: str = "") -> Any:
    """The report as a matplotlib Figure (Agg), not saved; all runs must share one mode."""
    # here: matplotlib (the plot extra) costs 1.0 s, only a figure needs it
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    modes = {_mode(r) for r in runs}
    if len(modes) != 1:
        raise ConfigError(", ".join(str(r.path) for r in runs), "",
                          f"cannot overlay runs of different modes ({', '.join(sorted(modes))})")
    mode = modes.pop()
    if mode not in _MEASURED:
        raise ConfigError(str(runs[0].path), "", f"no report for {mode}-mode runs (an "
                          "open-loop current program: plot its columns from the record)")
    unit = UNIT_LABEL["um" if mode == "deflection" else "C"]
    measured = _MEASURED[mode]
    labels = run_labels(runs)
    deflection = mode == "deflection"
    fig, axes = plt.subplots(3 if deflection else 2, 2, figsize=(13, 12 if deflection else 9),
                             layout="constrained")
    ax = {name: a for name, a in zip(
        ["psd", "self", "error", "input", "spectrum", "self_error"] if deflection else
        ["psd", "error", "input", "spectrum"], axes.flat, strict=True)}
    ref_drawn = False
    err_lo, err_hi = np.inf, -np.inf
    scored_max = 0.0
    steps = False  # step runs: the error axis is linear to +-1 um, logarithmic beyond
    # one colour per controller; with noise and no-noise runs overlaid, no noise is dotted
    noisy = [_noise(r) for r in runs]
    mixed = any(noisy) and not all(noisy)
    ctrl_names = [(r.meta.get("controller") or {}).get("name") or r.path.name for r in runs]
    palette = matplotlib.rcParams["axes.prop_cycle"].by_key()["color"]
    colours = {c: palette[i % len(palette)] for i, c in enumerate(dict.fromkeys(ctrl_names))}
    # the figure's one legend: the reference, each run (with its RMSE), what else is drawn
    entries: list[tuple[Any, str]] = []  # the reference and the runs
    extras: list[tuple[Any, str]] = []  # then the rest, once each
    for run, label, noise, ctrl in zip(runs, labels, noisy, ctrl_names, strict=True):
        style = {"color": colours[ctrl], "ls": ":" if mixed and not noise else "-"}
        t = run["t_s"] - run["t_s"][0] if len(run) else run["t_s"]
        scored = _scored_from(run)
        scored_max = max(scored_max, scored)
        keep = t >= scored - 1e-9
        ref = run["reference"]
        err = ref - run[measured]
        finite = keep & np.isfinite(err)
        rmse = float(np.sqrt(np.mean(err[finite] ** 2))) if finite.any() else float("nan")
        if not ref_drawn:
            (ref_line,) = ax["psd"].plot(t, ref, "k--", lw=1, label="reference")
            entries.append((ref_line, "reference"))
            if deflection:
                ax["self"].plot(t, ref, "k--", lw=1, label="reference")
            ref_drawn = True
        (line,) = ax["psd"].plot(t, run[measured], lw=1, label=label, **style)
        sse = (run.metrics or {}).get("steady_state_error_um")
        steps = steps or sse is not None
        scores = f"{label}: RMSE {rmse:.3g} {unit}" + (
            f", steady state {sse:.2f} {unit}" if sse is not None else "")
        entries.append((line, scores))
        ax["error"].plot(t[keep], err[keep], lw=0.8, **style, label=scores)
        if finite.any():
            err_lo, err_hi = min(err_lo, float(err[finite].min())), max(err_hi,
                                                                       float(err[finite].max()))
        if noise or not mixed:  # with noise runs given, their input is the one shown
            ax["input"].plot(t, run["current_cmd_A"] * 1e3, lw=0.8, color=style["color"],
                             label=f"{label}: applied" + (" (with noise)" if noise else ""))
        if noise:
            (own,) = ax["input"].plot(t, run["controller_A"] * 1e3, lw=0.8, ls="--",
                                      color="k", alpha=0.6, label=f"{label}: controller output")
            if not extras:
                extras.append((own, "Peltier input, dashed: the controller's output, without "
                                    "the noise"))
        if deflection:
            ax["self"].plot(t, run["deflection_self_um"], lw=1, label=label, **style)
            ax["self_error"].plot(t[keep], (run["deflection_self_um"] - run[measured])[keep],
                                  lw=0.8, label=label, **style)
        e = err[finite]
        if len(e) > 8:
            f, amp = spectrum(e - e.mean(), float(run.meta.get("period_s", 0.125)))
            ax["spectrum"].loglog(f[1:], amp[1:], lw=0.8, label=label, **style)
    what = "deflection" if deflection else "temperature"
    ax["psd"].set(xlabel="time (s)", ylabel=f"{what} ({unit})",
                  title="measured (PSD) deflection" if deflection else "RTD temperature")
    ax["error"].set(xlabel="time from the run's start (s)",
                    ylabel=f"error ({unit})",
                    title=f"tracking error, reference - {'PSD' if deflection else 'RTD'} "
                          "(scored part)")
    if np.isfinite(err_lo) and err_hi > err_lo:
        pad = 0.05 * (err_hi - err_lo)
        ax["error"].set_ylim(err_lo - pad, err_hi + pad)  # scaled to the scored part
    if steps:
        # a step's transient is tens of um, its steady-state error tenths: both readable
        ax["error"].set_yscale("symlog", linthresh=1.0)
        ax["error"].set_ylabel(f"error ({unit}; linear within ±1, logarithmic beyond)")
    ax["input"].set(xlabel="time (s)", ylabel="current (mA)", title="Peltier input")
    ax["spectrum"].set(xlabel="frequency (Hz)", ylabel=f"|E(f)| ({unit})",
                       title="tracking error spectrum (scored part)")
    if deflection:
        ax["self"].set(xlabel="time (s)", ylabel=f"deflection ({unit})",
                       title="self-sensed deflection (from the film's resistance)")
        ax["self_error"].set(xlabel="time (s)", ylabel=f"self-sensed - PSD ({unit})",
                             title="self-sensing error (scored part)")
    if scored_max > 0:
        for name in ("psd", "self", "input"):
            if name in ax:
                span = ax[name].axvspan(0.0, scored_max, color="0.85", zorder=0,
                                        label="pre-hold, not scored")
        extras.append((span, "pre-hold, not scored"))
    for a in ax.values():
        a.grid(True, alpha=0.3)
    entries += extras
    fig.legend([h for h, _ in entries], [text for _, text in entries],
               loc="outside lower center", ncols=2, fontsize=8, frameon=False)
    if title:
        fig.suptitle(title)
    return fig


def report_figure(run_dirs: Sequence[Path], out: Path, title: str = "") -> Path:
    # here: matplotlib (the plot extra), as in build_report_figure
    import matplotlib.pyplot as plt

    runs = [load_run(d) for d in run_dirs]
    try:
        fig = build_report_figure(runs, title)
    except KeyError as exc:  # a record of another version, or a stray samples.csv
        column = exc.args[0] if exc.args else ""
        run = next((r for r in runs if column not in r.samples), runs[0] if runs else None)
        where = str(run.path / "samples.csv") if run is not None else "report"
        raise ConfigError(where, "", f"no column {column!r}, which the report draws") from None
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out
