"""`vo2rig.open_run(path)`: a run record as metadata plus a pandas DataFrame with units.

The frame has one row per tick, indexed by `t` (seconds from the run's start; the same
values as its `t_s` column), with the record's columns; all units are in
`df.attrs["units"]` and each column taken from the frame carries its own,
`df["temperature_C"].attrs["unit"] == "C"` (a `RunFrame`, a DataFrame that attaches the
unit when a column is taken; pandas keeps `attrs` through many but not all operations:
`Run.units` is the reference). `time_utc` is each sample's wall time (record format 2).
The `flags` column stays as recorded; `Run.flags` decodes it into one boolean column per bit.

The Peltier current is two columns: `current_cmd_A`, what the loop commanded, and
`current_meas_A`, what the driver measured with the tick's sample (format 3; NaN from a
driver that cannot measure it).

Records written before format 2 stay readable: their `t_s` (the loop's clock, the machine's
uptime in daemon runs) is shifted to start at 0 and `Run.shifted_s` says by how much; they
have no wall time per sample. Records before format 3 have their one current column,
`current_A` (the command), as `current_cmd_A`, and `current_meas_A` all NaN.
"""

from __future__ import annotations

import csv
import datetime as _dt
import functools
import importlib.util
import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from vo2rig.api.errors import RecordUnreadable
from vo2rig.config.schema import ConfigError
from vo2rig.recording import column_long_names, load_run
from vo2rig.version import __version__

if TYPE_CHECKING:
    import pandas as pd
    import xarray as xr

# units of the columns of records older than format 2, which did not name them
_OLD_UNITS = {
    "t_s": "s", "deflection_self_um": "um", "deflection_actual_um": "um",
    "resistance_ohm": "ohm", "temperature_C": "C", "controller_A": "A", "noise_A": "A",
    "current_A": "A", "current_cmd_A": "A", "current_meas_A": "A", "lateness_ms": "ms",
    "flags": "", "wall_time_s": "s",
}
_OLD_FLAGS = {"1": "sensing_invalid", "2": "clamped", "4": "tripped", "8": "board_flag"}


# CF (UDUNITS) spellings of the record's units, where they differ: "C" is the coulomb there
_CF_UNITS = {"C": "degC", "": "1"}
EPOCH_UNITS = "seconds since 1970-01-01 00:00:00"
# meta.json keys that describe the variables (each has its units, long_name, flag_masks)
_PER_VARIABLE = ("units", "flags", "columns")
# global attributes renamed: `mode` clashes with netCDF writers' own attribute (scipy's)
_ATTR_RENAMES = {"mode": "run_mode"}


def cf_unit(unit: str) -> str:
    """The CF/UDUNITS spelling of a record's unit (`degC` for `C`, `1` for none)."""
    return _CF_UNITS.get(unit, unit)


def _put(attrs: dict[str, Any], name: str, value: Any) -> None:
    """Set attribute `name` when `value` is netCDF-legal: a string or a number (a bool as
    0/1), or a list of numbers (an array); None and nested values are left to meta_json."""
    name = re.sub(r"[^A-Za-z0-9_]", "_", name)
    if isinstance(value, bool):
        attrs[name] = int(value)
    elif isinstance(value, str | int | float):
        attrs[name] = value
    elif (isinstance(value, list) and value
          and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)):
        attrs[name] = np.asarray(value)


def _jsonable(value: Any) -> Any:
    return value.tolist() if isinstance(value, np.ndarray) else str(value)


def _cell(value: Any) -> str:
    v = float(value)
    return "" if v != v else repr(int(v)) if v.is_integer() and abs(v) < 1e15 else repr(v)


def _utc(unix_s: float) -> str:
    t = _dt.datetime.fromtimestamp(unix_s, tz=_dt.UTC)
    return t.isoformat(timespec="milliseconds").replace("+00:00", "Z")


_frame_class: Any = None


def _run_frame(pd: Any) -> Any:
    """The DataFrame subclass whose columns carry their unit (made once, on first use)."""
    global _frame_class
    if _frame_class is None:
        class RunFrame(pd.DataFrame):
            """A DataFrame whose columns carry their unit in `attrs["unit"]`."""

            @property
            def _constructor(self) -> Any:
                return RunFrame

            def __getitem__(self, key: Any) -> Any:
                out = super().__getitem__(key)
                if isinstance(out, pd.Series):
                    unit = self.attrs.get("units", {}).get(out.name)
                    if unit is not None:
                        out.attrs = {**out.attrs, "unit": unit}
                return out

        _frame_class = RunFrame
    return _frame_class


def _pandas() -> Any:
    try:
        import pandas as pd
    except ImportError:
        raise ImportError("vo2rig.open_run needs pandas: pip install 'vo2rig[data]'") from None
    return pd


@dataclass(frozen=True)
class Run:
    """One run record, as `vo2rig.open_run` and `vo2rig.simulate` return it.

    Only `data`, `flags` and `to_xarray()` need pandas (and xarray); the rest of a `Run`
    does not.

    Attributes:
        path: the run's directory.
        meta: its meta.json: experiment, controller, config, outcome, fault, `t0_utc` (the
            wall time of t = 0), units, ...
        metrics: its metrics.json (`rmse_um`, `max_error_um`, `steady_state_error_um`,
            `effort_sd_ma`, `self_sensing_rmse_um`, ...), None while the run is running.
        samples: the columns of samples.csv as numpy arrays, by name.
        units: the unit of every column (`um`, `C`, `A`, `ohm`, `s`, ...).
        flag_bits: the `flags` column's bits by value, named.
        record_format: the record's format version.
        shifted_s: subtracted from an old record's `t_s` so it starts at 0 (0 from format 2).
        truncated_rows: rows dropped at the end (a writer that died mid-line).
    """

    path: Path
    meta: dict[str, Any]
    metrics: dict[str, Any] | None
    samples: dict[str, Any]  # column -> numpy array, as samples.csv holds them
    units: dict[str, str]
    flag_bits: dict[int, str]
    record_format: int
    shifted_s: float  # subtracted from an old record's t_s (0 for format 2)
    truncated_rows: int
    # events.jsonl (format 4): a hold run's setpoint changes, each a dict with its t_s
    events: tuple[dict[str, Any], ...] = ()

    @functools.cached_property
    def data(self) -> pd.DataFrame:
        """The samples as a pandas DataFrame, one row per tick.

        The index is named `t`: the run's time in s from its first row (the same values as
        the `t_s` column, which stays). `time_utc` is each sample's wall time. A column taken
        from the frame carries its unit in `attrs["unit"]`; `attrs["units"]` has them all.
        The Peltier current is `current_cmd_A` (commanded) and `current_meas_A` (measured;
        NaN from a driver that cannot measure it). Built on first use; needs pandas.

        Raises:
            ImportError: pandas is not installed (`pip install 'vo2rig[data]'`)."""
        pd = _pandas()
        df = _run_frame(pd)(self.samples)
        if "flags" in df:
            df["flags"] = df["flags"].astype(int)
        if "wall_time_s" in df:
            df["time_utc"] = pd.to_datetime(df["wall_time_s"], unit="s", utc=True)
        df = df.set_index("t_s", drop=False)
        df.index.name = "t"
        df.attrs["units"] = {c: self.units.get(c, "") for c in df.columns}
        df.attrs["run_id"] = self.run_id
        return df

    @property
    def run_id(self) -> str:
        """The run's id: its directory's name."""
        return str(self.meta.get("run_id") or self.path.name)

    @property
    def outcome(self) -> str | None:
        """completed, stopped, aborted, faulted or interrupted; None while running."""
        return self.meta.get("outcome")

    @property
    def mode(self) -> str:
        """deflection, temperature or current: what the reference column is."""
        return str(self.meta.get("mode") or "deflection")

    @property
    def flags(self) -> pd.DataFrame:
        """The `flags` column decoded: one boolean column per bit, named as in meta.json."""
        pd = _pandas()
        raw = self.data["flags"].astype(int)
        return pd.DataFrame({name: (raw & bit) != 0 for bit, name in self.flag_bits.items()},
                            index=self.data.index)

    def to_xarray(self) -> xr.Dataset:
        """The samples as a self-describing xarray Dataset on the `t_s` coordinate (CF
        conventions): each variable has its `units` (UDUNITS spelling: `degC` for the
        record's `C`, `1` for the flags) and a `long_name`, the flags their `flag_masks` and
        `flag_meanings`, `wall_time_s` is "seconds since 1970-01-01" (a reader decodes it
        as UTC dates). The Dataset's attrs hold the run's metadata: its scalars (the
        experiment's mode as `run_mode`), the scalars of its sections flattened
        (`experiment_name`, `controller_name`, `config_sha256`, ...), the resolved config
        as JSON (`config_resolved`), the whole meta.json as JSON (`meta_json`) and the
        metrics (`metric_<name>`, `metrics_json`). Needs xarray.

        Raises:
            ImportError: xarray is not installed (`pip install 'vo2rig[data]'`)."""
        try:
            import xarray as xr
        except ImportError:
            raise ImportError("Run.to_xarray needs xarray: pip install 'vo2rig[data]'") from None
        frame = self.data.drop(columns=[c for c in ("time_utc", "t_s") if c in self.data])
        frame.index.name = "t_s"
        ds = xr.Dataset.from_dataframe(frame)
        long_names = column_long_names(self.mode)
        for name in ds.variables:
            key = str(name)
            attrs: dict[str, Any] = {"long_name": long_names.get(key, key),
                                     "units": cf_unit(self.units.get(key, ""))}
            if key == "t_s":
                attrs["axis"] = "T"
            elif key == "wall_time_s":
                attrs.update(units=EPOCH_UNITS, standard_name="time", calendar="standard")
            elif key == "flags":
                bits = sorted(self.flag_bits)
                attrs["flag_masks"] = np.array(bits, dtype=np.int64)
                attrs["flag_meanings"] = " ".join(self.flag_bits[b] for b in bits)
            ds[name].attrs = attrs
        ds.attrs = self.attributes()
        return ds

    def attributes(self) -> dict[str, Any]:
        """The run's metadata as netCDF-legal global attributes (strings, numbers, arrays of
        numbers), described in `to_xarray`."""
        attrs: dict[str, Any] = {
            "Conventions": "CF-1.8",
            "title": f"vo2rig run {self.run_id}",
            "source": f"vo2rig {__version__}",
        }
        for key, value in self.meta.items():
            if key in _PER_VARIABLE:
                continue
            name = _ATTR_RENAMES.get(key, key)
            if isinstance(value, dict):
                for sub, item in value.items():
                    _put(attrs, f"{name}_{sub}", item)
            else:
                _put(attrs, name, value)
        resolved = (self.meta.get("config") or {}).get("resolved")
        if resolved is not None:
            attrs["config_resolved"] = json.dumps(resolved, default=str)
        attrs["meta_json"] = json.dumps(self.meta, default=str)
        if self.metrics is not None:
            for key, value in self.metrics.items():
                _put(attrs, f"metric_{key}", value)
            attrs["metrics_json"] = json.dumps(self.metrics, default=str)
        return attrs

    def to_netcdf(self, path: str | Path) -> Path:
        """Write the record as one NetCDF4 (HDF5) file, `to_xarray`'s Dataset, compressed;
        `xarray.open_dataset(path)` reads it back. Needs xarray and h5netcdf (the `data`
        extra)."""
        if importlib.util.find_spec("h5netcdf") is None or importlib.util.find_spec(
                "h5py") is None:
            raise ImportError("Run.to_netcdf needs h5netcdf and h5py: "
                              "pip install 'vo2rig[data]'")
        ds = self.to_xarray()
        encoding = {str(name): {"zlib": True, "complevel": 4} for name in ds.data_vars}
        out = Path(path)
        ds.to_netcdf(out, engine="h5netcdf", encoding=encoding)
        return out

    def to_parquet(self, path: str | Path) -> Path:
        """Write the samples (`data`, with `time_utc`) as one Parquet file: each column's
        `units` and `long_name` in its field metadata, the run's attributes (`attributes`)
        in the file's, `pandas.read_parquet` gives back `data` with its `attrs["units"]`.
        Needs pandas and pyarrow (the `parquet` extra)."""
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            raise ImportError("Run.to_parquet needs pyarrow: pip install 'vo2rig[parquet]'"
                              ) from None
        frame = self.data.reset_index(drop=True)
        frame.attrs = {"units": dict(self.data.attrs["units"]), "run_id": self.run_id}
        table = pa.Table.from_pandas(frame, preserve_index=False)
        long_names = column_long_names(self.mode)
        fields = []
        for f in table.schema:
            meta = {"units": self.units.get(f.name, ""),
                    "long_name": long_names.get(f.name, f.name)}
            fields.append(f.with_metadata({k: v.encode() for k, v in meta.items()}))
        file_meta = dict(table.schema.metadata or {})
        file_meta[b"vo2rig"] = json.dumps(self.attributes(), default=_jsonable).encode()
        table = pa.Table.from_arrays(table.columns, schema=pa.schema(fields, file_meta))
        out = Path(path)
        pq.write_table(table, out)
        return out

    def to_csv(self, path: str | Path) -> Path:
        """Write the samples as one CSV file whose column names carry their units: the
        record's, with `reference` named after its unit (`reference_um`, `reference_C`,
        `reference_A`) and `time_utc` (ISO 8601) after `wall_time_s`. Needs no pandas."""
        ref_unit = self.units.get("reference", "")
        names = [f"reference_{ref_unit}" if c == "reference" and ref_unit else c
                 for c in self.samples]
        columns = [np.asarray(v) for v in self.samples.values()]
        wall = self.samples.get("wall_time_s")
        out = Path(path)
        with open(out, "w", encoding="utf-8", newline="") as f:
            w = csv.writer(f, lineterminator="\n")
            w.writerow([*names, *(["time_utc"] if wall is not None else [])])
            for i in range(len(columns[0]) if columns else 0):
                row = [_cell(c[i]) for c in columns]
                if wall is not None:
                    row.append(_utc(float(wall[i])))
                w.writerow(row)
        return out

    def __repr__(self) -> str:
        n = len(next(iter(self.samples.values()), ()))
        return f"Run({self.run_id!r}, outcome={self.outcome!r}, mode={self.mode!r}, {n} samples)"


def open_run(path: str | Path) -> Run:
    """Read a run record: its samples.csv, meta.json and metrics.json.

    A truncated last row (the writer died mid-line) is dropped and counted in
    `Run.truncated_rows`; records of older formats open too.

    Args:
        path: the run's directory (`runs/20261216T190412-step-pid`).

    Returns:
        The record as a `Run`.

    Raises:
        RecordUnreadable: not a readable run record (no samples.csv, a corrupt row, a bad
            meta.json); the message names the file."""
    try:
        raw = load_run(path)
    except ConfigError as exc:
        raise RecordUnreadable(str(exc)) from None
    except OSError as exc:
        raise RecordUnreadable(
            f"{path}: cannot read the run record: {exc.strerror or exc}") from None
    meta = raw.meta
    fmt = int(meta.get("record_format") or 1)
    units = dict(meta.get("units") or {})
    if not units:
        ref_unit = meta.get("reference_unit") or "um"
        units = {c: ref_unit if c == "reference" else _OLD_UNITS.get(c, "")
                 for c in raw.samples}
    if "current_A" in units and "current_A" not in raw.samples:  # format < 3, read anew
        units["current_cmd_A"] = units["current_meas_A"] = units.pop("current_A")
    flags = {int(k): str(v) for k, v in (meta.get("flags") or _OLD_FLAGS).items()}
    samples = dict(raw.samples)
    shifted = 0.0
    t = samples.get("t_s")
    if fmt < 2 and t is not None and len(t):
        shifted = float(t[0])
        samples["t_s"] = t - shifted
    if "wall_time_s" in samples:
        units["time_utc"] = "UTC"
    return Run(Path(path), meta, raw.metrics, samples, units, flags, fmt, shifted,
               raw.truncated_rows, raw.events)


__all__ = ["Run", "open_run"]
