"""`vo2rig campaign` (Monte Carlo over a plant family) and `vo2rig family sample`."""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

from vo2rig.cli.errors import EXIT_BUSY, CliError

_SCHEDULER = re.compile(r"^(tcp|tls|inproc|ucx)://[^\s]+$")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("campaign", help="a campaign: draws x controllers x experiments")
    p.add_argument("file", metavar="CAMPAIGN.yaml",
                   help="the campaign file: a name in config/campaigns/ or a path")
    p.add_argument("--workers", type=int, help="local worker processes (default: all cores)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="a dask.distributed scheduler, e.g. tcp://host:8786")
    p.add_argument("--out", help="output directory; an existing one is resumed "
                   "(default: a new campaigns/<UTC start>-<name>)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON, no progress")
    p.add_argument("--no-figures", action="store_true", help="tables only (figures take "
                   "seconds to tens of seconds)")
    p.set_defaults(func=run_campaign_cmd)
    f = sub.add_parser("family", help="plant families")
    fsub = f.add_subparsers(dest="family_command", metavar="SUBCOMMAND", required=True)
    s = fsub.add_parser("sample", help="print draws of a family")
    s.add_argument("family", metavar="FAMILY", help="a name in config/families/ or a path")
    s.add_argument("--n", type=int, default=5, help="number of draws (default 5)")
    s.add_argument("--seed", default="design",
                   help="a seed set's name (design, held-out) or an integer (default design)")
    s.add_argument("--first", type=int, default=0, help="index of the first draw")
    s.add_argument("--config", help="rig config whose directory holds families/")
    s.add_argument("--json", action="store_true", help="the draws as JSON on stdout")
    s.set_defaults(func=run_family_sample)


def run_campaign_cmd(args: argparse.Namespace) -> int:
    # here: campaign.runner costs 0.45 s; --help and usage errors answer without it
    from vo2rig.campaign.runner import CampaignBusy, default_out, progress_stream, run_campaign
    from vo2rig.campaign.spec import load_campaign
    from vo2rig.campaign.summary import markdown

    if args.workers is not None and not 1 <= args.workers <= 1024:
        raise CliError(f"--workers: expected 1 .. 1024, got {args.workers}")
    if args.scheduler is not None and not _SCHEDULER.match(args.scheduler):
        raise CliError(f"--scheduler: expected an address like tcp://host:8786, got "
                       f"{args.scheduler!r}")
    if args.scheduler and args.workers:
        raise CliError("--workers and --scheduler: give one (the cluster has its own workers)")
    campaign = load_campaign(args.file)
    out = Path(args.out) if args.out else default_out(campaign)
    try:
        stats = run_campaign(campaign, out, workers=args.workers, scheduler=args.scheduler,
                             progress=progress_stream(args.json),
                             figures=not args.no_figures)
    except CampaignBusy as exc:
        raise CliError(str(exc), EXIT_BUSY) from None
    summary = json.loads((out / "summary.json").read_text())
    if args.json:
        print(json.dumps({"run": stats.as_dict(), "summary": summary}))
        return 0
    print(markdown(summary))
    print(f"{stats.points_computed} points computed, {stats.points_resumed} resumed, in "
          f"{stats.wall_s:.1f} s on {stats.workers} workers ({stats.points_per_s:.2f} "
          f"points/s) -> {out}/results.csv, summary.md, figures/")
    return 0


def run_family_sample(args: argparse.Namespace) -> int:
    # here: plant.family costs 0.11 s; --help and usage errors answer without it
    from vo2rig.config.rig import find_config
    from vo2rig.plant.family import MAX_DRAWS, PARAMETERS, find_family, load_family

    if not 1 <= args.n <= 100_000:
        raise CliError(f"--n: expected 1 .. 100000, got {args.n}")
    if not 0 <= args.first < MAX_DRAWS:
        raise CliError(f"--first: expected 0 .. {MAX_DRAWS - 1}, got {args.first}")
    seed: int | str = int(args.seed) if re.fullmatch(r"\d+", args.seed) else args.seed
    found = find_config(args.config) if args.config else None
    config_dir = found.parent if found is not None else None
    path = find_family(args.family, config_dir)
    if not path.exists():
        raise CliError(f"{path}: no such family file", 2)
    fam = load_family(path)
    draws = list(fam.draws(seed, args.n, args.first))
    if args.json:
        print(json.dumps({"family": fam.name, "path": str(fam.path), "sha256": fam.sha256,
                          "varying": fam.varying(), "draws": [d.as_dict() for d in draws]}))
        return 0
    d0 = draws[0]
    print(f"family {fam.name} ({fam.path}), seed {d0.seed}"
          + (f" ({d0.seed_set})" if d0.seed_set else "") + f", draws {args.first}.."
          f"{args.first + args.n - 1}; * = varied")
    names = [p.name for p in PARAMETERS]
    varying = set(fam.varying())
    width = max(len(n) for n in names) + 2
    for start in range(0, len(draws), 8):
        chunk = draws[start:start + 8]
        print(f"{'index':{width}s}" + "".join(f"{d.index:>12d}" for d in chunk))
        for n in names:
            mark = "*" if n in varying else " "
            print(f"{mark}{n:{width - 1}s}" + "".join(
                f" {d.options()[n]:>11s}" if n in d.options() else f" {d.values[n]:11.5g}"
                for d in chunk))
        print()
    return 0
