"""A campaign's figures (matplotlib, the optional `plot` extra).

- `distribution-<experiment>.png`: per metric, the distribution over draws of each
  controller (box: quartiles, whiskers 5-95 %, points beyond);
- `<metric>-vs-parameters-<experiment>.png`: the metric of each point against each
  parameter the family varies, one colour per controller (rmse_um).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from vo2rig.campaign.points import METRICS, PARAM_PREFIX
from vo2rig.campaign.spec import Campaign


def write_figures(campaign: Campaign, rows: list[dict[str, Any]], out: Path) -> list[Path]:
    # here: matplotlib (the plot extra) costs 1.0 s, only the figures need it
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    files = []
    ctrls = list(campaign.spec.controllers)
    varying = campaign.family.varying()
    for exp in campaign.spec.experiments:
        ok = [r for r in rows if r["experiment"] == exp and r["outcome"] == "completed"]
        metrics = [m for m in METRICS if any(r.get(m) is not None for r in ok)]
        if not metrics:
            continue
        fig, axes = plt.subplots(1, len(metrics), figsize=(3.2 * len(metrics), 3.8),
                                 squeeze=False)
        for ax, m in zip(axes[0], metrics, strict=True):
            data = [[r[m] for r in ok if r["controller"] == c and r.get(m) is not None]
                    for c in ctrls]
            ax.boxplot([d or [math.nan] for d in data], whis=(5, 95))
            ax.set_xticks(range(1, len(ctrls) + 1), ctrls, rotation=30, ha="right")
            ax.set_title(m, fontsize=9)
        fig.suptitle(f"{campaign.name}: {exp}, {len({r['draw_index'] for r in ok})} draws")
        fig.tight_layout()
        path = out / f"distribution-{exp}.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        files.append(path)
        if not varying:
            continue
        for m in [x for x in ("rmse_um",) if x in metrics]:
            cols = min(6, len(varying))
            nrows = math.ceil(len(varying) / cols)
            fig, axes = plt.subplots(nrows, cols, figsize=(2.6 * cols, 2.3 * nrows),
                                     squeeze=False)
            for k, name in enumerate(varying):
                ax = axes[k // cols][k % cols]
                for c in ctrls:
                    pts = [(r[PARAM_PREFIX + name], r[m]) for r in ok
                           if r["controller"] == c and r.get(m) is not None]
                    if pts:
                        xs, ys = zip(*pts, strict=True)
                        ax.plot(xs, ys, ".", ms=3, label=c)
                ax.set_xlabel(name, fontsize=7)
                ax.tick_params(labelsize=6)
                ax.locator_params(nbins=3)
            for k in range(len(varying), nrows * cols):
                axes[k // cols][k % cols].axis("off")
            axes[0][0].legend(fontsize=6)
            fig.suptitle(f"{campaign.name}: {exp}, {m} vs each varied parameter")
            fig.subplots_adjust(left=0.05, right=0.98, bottom=0.08, top=0.92, wspace=0.3,
                                hspace=0.6)
            path = out / f"{m}-vs-parameters-{exp}.png"
            fig.savefig(path, dpi=80)
            plt.close(fig)
            files.append(path)
    return files
