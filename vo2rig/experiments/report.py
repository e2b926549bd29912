"""Figures like the paper's from run records: deflection vs reference, error, effort, spectrum."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from vo2rig.experiments.metrics import spectrum
from vo2rig.recording import load_run


def report_figure(run_dirs: Sequence[Path], out: Path, title: str = "") -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = [load_run(d) for d in run_dirs]
    fig, ax = plt.subplots(2, 2, figsize=(12, 8))
    ref_drawn = False
    for run in runs:
        label = (run.meta.get("controller") or {}).get("name", run.path.name)
        t = run["t_s"] - run["t_s"][0] if len(run) else run["t_s"]
        scored = run.metrics.get("scored_from_s", 0.0) if run.metrics else 0.0
        keep = t >= scored
        ref = run["reference"]
        err = ref - run["deflection_actual_um"]
        if not ref_drawn:
            ax[0, 0].plot(t, ref, "k--", lw=1, label="reference")
            ref_drawn = True
        ax[0, 0].plot(t, run["deflection_actual_um"], lw=1, label=f"{label} (PSD)")
        ax[0, 1].plot(t, err, lw=0.8, label=label)
        ax[1, 0].plot(t, run["controller_A"] * 1e3, lw=0.8, label=label)
        e = err[keep & np.isfinite(err)]
        if len(e) > 8:
            f, amp = spectrum(e - e.mean(), float(run.meta.get("period_s", 0.125)))
            ax[1, 1].loglog(f[1:], amp[1:], lw=0.8, label=label)
    ax[0, 0].set(xlabel="time (s)", ylabel="deflection (um)", title="actual deflection")
    ax[0, 1].set(xlabel="time (s)", ylabel="error (um)", title="tracking error (ref - PSD)")
    ax[1, 0].set(xlabel="time (s)", ylabel="controller effort (mA)", title="controller effort")
    ax[1, 1].set(xlabel="frequency (Hz)", ylabel="|E(f)| (um)",
                 title="tracking error spectrum (scored part)")
    for a in ax.flat:
        a.grid(True, alpha=0.3)
        a.legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out
