"""Design plots for `vo2rig design --plot` (matplotlib, Agg backend, imported lazily)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from vo2rig.control.analysis import Analysis
from vo2rig.control.config import ControlConfig
from vo2rig.control.lti import DiscreteController, StateSpace
from vo2rig.control.models import plant_ss


def write_design_plot(
    path: str | Path,
    name: str,
    cfg: ControlConfig,
    K: StateSpace,
    Kd: DiscreteController,
    an: Analysis,
    gamma: float | None = None,
) -> None:
    """Weighted closed loop (|M11|, sigma_max(M22), mu bound), controller Bode, loop shapes."""
    # here: matplotlib (the plot extra) costs 1.0 s, only the design plot needs it
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    w = an.w
    nyq = math.pi / Kd.sample_time_s
    wd = w[w < nyq]
    kc = K.freqresp(1j * w)
    kz = Kd.freqresp(wd)
    G = plant_ss(cfg.model)
    L = G.freqresp(1j * w) * kc
    S = 1.0 / (1.0 + L)

    def db(x: np.ndarray) -> np.ndarray:
        return 20.0 * np.log10(np.maximum(np.abs(x), 1e-300))

    fig, ax = plt.subplots(2, 2, figsize=(11, 8), constrained_layout=True)
    a = ax[0, 0]
    a.semilogx(w, db(an.m11_w), label=f"|M11| (peak {an.m11_hinf:.3f})")
    a.semilogx(w, db(an.m22_w),
               label=f"sigma_max M22, nominal perf. (peak {an.nominal_performance:.3f})")
    a.semilogx(w, db(an.mu_w), "--", label=f"mu upper bound (peak {an.mu_peak:.3f})")
    if gamma is not None:
        a.axhline(float(db(np.array(gamma))), color="k", lw=0.8, ls=":",
                  label=f"gamma {gamma:.3f}")
    a.set_title(f"{name}: weighted closed loop")
    a.set_xlabel("frequency (rad/s)")
    a.set_ylabel("magnitude (dB)")
    a.legend(fontsize=8)
    a.grid(True, which="both", alpha=0.3)

    a = ax[0, 1]
    a.semilogx(w, db(kc), label="continuous K(s)")
    a.semilogx(wd, db(kz), "--", label=f"discrete ({Kd.method}, {Kd.sample_time_s:g} s)")
    a.axvline(nyq, color="k", lw=0.8, ls=":", label="Nyquist")
    a.set_title("controller magnitude")
    a.set_xlabel("frequency (rad/s)")
    a.set_ylabel("magnitude (dB re 1 A/µm)")
    a.legend(fontsize=8)
    a.grid(True, which="both", alpha=0.3)

    a = ax[1, 1]
    a.semilogx(w, np.degrees(np.unwrap(np.angle(kc))), label="continuous")
    a.semilogx(wd, np.degrees(np.unwrap(np.angle(kz))), "--", label="discrete")
    a.axvline(nyq, color="k", lw=0.8, ls=":", label="Nyquist")
    a.set_title("controller phase (sign as applied)")
    a.set_xlabel("frequency (rad/s)")
    a.set_ylabel("phase (°)")
    a.legend(fontsize=8)
    a.grid(True, which="both", alpha=0.3)

    a = ax[1, 0]
    a.semilogx(w, db(L), label="|L| = |G K|")
    a.semilogx(w, db(S), label="|S|")
    a.semilogx(w, db(1 - S), label="|T|")
    m = an.margins
    a.set_title(
        f"loop: GM {m.gain_margin_db:.1f} dB, PM {m.phase_margin_deg:.1f} deg"
    )
    a.set_xlabel("frequency (rad/s)")
    a.set_ylabel("magnitude (dB)")
    a.legend(fontsize=8)
    a.grid(True, which="both", alpha=0.3)

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
