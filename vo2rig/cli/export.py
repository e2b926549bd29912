"""`vo2rig export`: a run record as one self-describing file (NetCDF, CSV or Parquet)."""

from __future__ import annotations

import argparse
from pathlib import Path

from vo2rig.cli.errors import CliError

FORMATS = {"netcdf": ".nc", "csv": ".csv", "parquet": ".parquet"}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "export", help="write a run record as one NetCDF, CSV or Parquet file",
        description="Write a run record (a directory of samples.csv and meta.json) as one "
                    "file: NetCDF4 (CF units and long names on every variable, the run's "
                    "metadata and resolved config as attributes), CSV (units in the column "
                    "names) or Parquet (units in the field metadata).")
    p.add_argument("run_dir", metavar="RUN_DIR", help="the run's directory (runs/<run id>)")
    p.add_argument("--format", choices=list(FORMATS), default="netcdf",
                   help="file format (default: netcdf; it needs the 'data' extra, parquet "
                        "the 'parquet' extra)")
    p.add_argument("-o", "--output", metavar="PATH",
                   help="file to write (default: <run id>.nc, .csv or .parquet in the "
                        "current directory)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    # here: api.records costs 0.35 s; --help and usage errors answer without it
    from vo2rig.api.errors import RecordUnreadable
    from vo2rig.api.records import open_run

    try:
        record = open_run(args.run_dir)
    except RecordUnreadable as exc:
        raise CliError(str(exc)) from None
    out = Path(args.output or f"{record.run_id}{FORMATS[args.format]}")
    if out.is_dir():
        raise CliError(f"-o {out}: is a directory; name the file to write")
    writer = {"netcdf": record.to_netcdf, "csv": record.to_csv,
              "parquet": record.to_parquet}[args.format]
    try:
        writer(out)
    except ImportError as exc:
        raise CliError(f"--format {args.format}: {exc}") from None
    except OSError as exc:
        raise CliError(f"{out}: cannot write: {exc.strerror or exc}") from None
    print(out)
    return 0
