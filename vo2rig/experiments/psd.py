"""`vo2rig calibrate-psd`: the PSD's sensitivity and offset from two known deflections.

The paper's method: the cantilever is at 0 um at 20 C (monoclinic, below the transition) and
70 um at 85 C (fully transformed); a side-view camera can give other values for a lab's own
cantilever. The stage is held at each temperature by the temperature PID on the RTD (one
`sweep` run, start -> high -> start, through the configured driver and the same loop), the PSD
voltage is averaged over the last `average_s` of each hold, and the line through the two
points is the calibration.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vo2rig.clock import VirtualClock, WallClock
from vo2rig.config.rig import LoadedConfig
from vo2rig.config.schema import ConfigError
from vo2rig.experiments.bench import Bench
from vo2rig.experiments.calibrate import record_cycle
from vo2rig.recording import load_run
from vo2rig.sensing.branches import CalibrationError
from vo2rig.sensing.psd_calibration import (
    FORMAT,
    FORMAT_VERSION,
    PsdCalibration,
    PsdPoint,
    save_psd_calibration,
)

DEFAULT_FILE = "calibration/psd.yaml"
ON_TARGET_C = 1.0  # the mean temperature of a window must be this close to its target


@dataclass(frozen=True)
class PsdResult:
    calibration: PsdCalibration
    path: Path
    run_dir: Path


def _window(data: Any, target_C: float, before: np.ndarray | None, average_s: float,
            period_s: float, psd: Any, deflection_um: float) -> PsdPoint:
    ref, temp = data["reference"], data["temperature_C"]
    on = np.isclose(ref, target_C, atol=1e-6)
    if before is not None:
        on &= before
    idx = np.flatnonzero(on)
    n = max(2, int(round(average_s / period_s)))
    if len(idx) < n:
        raise CalibrationError(f"{data.path.name}: fewer than {n} samples held at "
                               f"{target_C:g} C")
    idx = idx[-n:]
    mean_t = float(np.mean(temp[idx]))
    if abs(mean_t - target_C) > ON_TARGET_C:
        raise CalibrationError(f"{data.path.name}: the stage was at {mean_t:.1f} C, not "
                               f"{target_C:g} C, when the PSD was averaged: the temperature "
                               f"program was not followed (current limit, or the PID)")
    # the record holds the PSD deflection converted with the loop's sensitivity and offset
    volts = psd.offset_V + psd.sensitivity_V_per_um * data["deflection_actual_um"][idx]
    return PsdPoint(temperature_C=round(mean_t, 4), deflection_um=deflection_um,
                    psd_V=float(np.mean(volts)), psd_sd_V=float(np.std(volts)),
                    samples=len(idx))


def calibrate_psd(loaded: LoadedConfig, *, low: tuple[float, float] = (20.0, 0.0),
                  high: tuple[float, float] = (85.0, 70.0), rate_C_per_s: float = 0.05,
                  hold_s: float = 60.0, settle_s: float = 120.0, average_s: float = 20.0,
                  out: str | None = None, runs_dir: str | None = None,
                  log: Any = None) -> PsdResult:
    """Hold (low_C, then high_C), average the PSD at each, write the calibration file.

    `low` and `high` are (temperature_C, known deflection_um)."""
    if average_s > min(hold_s, settle_s):
        raise ConfigError("calibrate-psd", "--average-s", f"expected at most the hold and the "
                          f"settle ({min(hold_s, settle_s):g} s), got {average_s:g}")
    if low[1] == high[1]:
        raise ConfigError("calibrate-psd", "--high-um", "expected a deflection different from "
                          "--low-um")
    rig = loaded.rig
    simulated = rig.driver.simulated
    # recorded with the config's own PSD numbers (the file may not exist yet, or be stale)
    raw = dataclasses.replace(rig.channels, psd=dataclasses.replace(rig.channels.psd,
                                                                    calibration_file=None))
    uncal = dataclasses.replace(loaded, rig=dataclasses.replace(rig, channels=raw))
    bench = Bench(uncal, VirtualClock() if simulated else WallClock(), runs_dir=runs_dir,
                  log=log, self_sensing=False)
    overrides = {"start_C": low[0], "turning_points_C": [high[0]], "rate_C_per_s": rate_C_per_s,
                 "hold_s": hold_s, "settle_s": settle_s}
    bench.open()
    try:
        run_dir = record_cycle(bench, "sweep", overrides)
    finally:
        bench.close()
    data = load_run(run_dir)
    period = rig.loop.period_s
    psd = bench.channels.psd
    ref = data["reference"]
    # the low point is the settle before the ramp (the program returns to low_C at its end)
    first_ramp = int(np.argmax(~np.isclose(ref, low[0], atol=1e-6)))
    before = np.arange(len(ref)) < first_ramp
    a = _window(data, low[0], before, average_s, period, psd, low[1])
    b = _window(data, high[0], None, average_s, period, psd, high[1])
    sensitivity = (b.psd_V - a.psd_V) / (b.deflection_um - a.deflection_um)
    if sensitivity <= 0:
        raise CalibrationError(f"{run_dir.name}: the PSD voltage went from {a.psd_V:.4g} V to "
                               f"{b.psd_V:.4g} V as the cantilever bent from {a.deflection_um:g}"
                               f" to {b.deflection_um:g} um: its outputs are swapped or the "
                               f"spot does not follow the cantilever")
    cal = PsdCalibration(
        format=FORMAT, format_version=FORMAT_VERSION, rig_id=rig.rig_id,
        created=dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        recording=run_dir.name, sensitivity_V_per_um=float(sensitivity),
        offset_V=float(a.psd_V - sensitivity * a.deflection_um), points=(a, b))
    target = Path(out) if out else loaded.resolve(rig.channels.psd.calibration_file
                                                  or DEFAULT_FILE)
    return PsdResult(cal, save_psd_calibration(target, cal), run_dir)
