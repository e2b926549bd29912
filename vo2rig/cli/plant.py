"""`vo2rig plant characterize`: the simulated rig's figures beside the paper's."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from vo2rig.cli.errors import CliError
from vo2rig.cli.simulate import PAPER_TABLE1


def register(sub: argparse._SubParsersAction) -> None:
    plant = sub.add_parser("plant", help="the simulated rig")
    plant_sub = plant.add_subparsers(dest="plant_command", metavar="ACTION", required=True)
    p = plant_sub.add_parser("characterize", help="major loop, Table I steps, real-time factor")
    p.add_argument("--config", help="rig config file")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", metavar="FILE", help="write a PNG of the four characteristics")
    p.set_defaults(func=run_characterize)


def run_characterize(args: argparse.Namespace) -> int:
    # here: experiments.characterize costs 0.56 s; --help and usage errors answer without it
    from vo2rig.config.rig import load_config
    from vo2rig.experiments.characterize import characterize

    rig = load_config(args.config).rig
    figures, loop, steps = characterize(rig)
    if args.plot:
        _plot(Path(args.plot), loop, steps)
    if args.json:
        print(json.dumps(figures))
        return 0
    print("simulated rig, quasi-static major loop 20 -> 85 -> 20 C")
    for key, value in figures.items():
        if key != "table1":
            print(f"  {key:28s} {value:10.3f}")
    print("Table I steps (steady state after a step from 0 A)   sim      paper")
    for row in figures["table1"]:
        paper = PAPER_TABLE1.get(row["current_A"], (float("nan"),))[0]
        print(f"  {row['current_A']:+.1f} A   T = {row['temperature_C']:6.2f} C   "
              f"(paper {paper:5.1f} C)   tau = {row['tau_s']:5.2f} s")
    if args.plot:
        print(f"plot: {args.plot}")
    return 0


def _plot(path: Path, loop, steps) -> None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:
        raise CliError("--plot needs matplotlib: pip install 'vo2rig[plot]'") from exc
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(2, 2, figsize=(11, 8))
    h, c = loop.heating, loop.cooling
    t, y, r = loop.temperature_C, loop.deflection_um, loop.resistance_ohm
    ax[0, 0].plot(t[h], y[h], label="heating")
    ax[0, 0].plot(t[c], y[c], label="cooling")
    ax[0, 0].set(xlabel="temperature (°C)", ylabel="deflection (µm)", title="deflection vs T")
    ax[0, 1].semilogy(t[h], r[h], label="heating")
    ax[0, 1].semilogy(t[c], r[c], label="cooling")
    ax[0, 1].set(xlabel="temperature (°C)", ylabel="resistance (Ω)", title="resistance vs T")
    ax[1, 0].semilogx(r[h], y[h], label="heating")
    ax[1, 0].semilogx(r[c], y[c], label="cooling")
    ax[1, 0].set(xlabel="resistance (Ω)", ylabel="deflection (µm)", title="deflection vs R")
    for s in steps:
        ax[1, 1].plot(s.t_s, s.temperature_C, label=f"{s.current_A:+.1f} A")
    ax[1, 1].set(xlabel="time (s)", ylabel="RTD temperature (°C)", title="Table I current steps")
    for a in ax.flat:
        a.grid(True, alpha=0.3)
        a.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
