"""The PSD calibration file: sensitivity and offset measured on the rig (`vo2rig calibrate-psd`).

The PSD reads V = offset_V + sensitivity_V_per_um * deflection. `calibrate-psd` records the
PSD voltage at two known deflections (the paper's: 0 um at 20 C and 70 um at 85 C, or values
measured from the side view) and writes this file; the rig config points to it
(`channels.psd.calibration_file`) and the loop's channel conversion then uses its two numbers
instead of the config's `channels.psd.sensitivity_V_per_um` and `offset_V`. The simulated
rig's own sensor keeps the config's values: the file changes the conversion, not the physics.

Strict like every file vo2rig reads: format and version first, unknown or missing keys,
wrong types and out-of-range numbers are one ConfigError naming the file and the key.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final, Literal

import yaml

from vo2rig.config.files import read_yaml
from vo2rig.config.schema import (
    DEFLECTION_MAX_UM,
    DEFLECTION_MIN_UM,
    STAGE_MAX_C,
    STAGE_MIN_C,
    ConfigError,
    build,
    num,
    to_plain,
)
from vo2rig.sensing.config import ChannelsConfig

FORMAT: Final = "vo2rig-psd-calibration"
FORMAT_VERSION = 1
_HEADER = "# vo2rig PSD calibration, written by `vo2rig calibrate-psd`. Checked when loaded.\n"


@dataclass(frozen=True)
class PsdPoint:
    """One known deflection and the PSD voltage averaged there."""

    temperature_C: float = num(ge=STAGE_MIN_C, le=STAGE_MAX_C)
    deflection_um: float = num(ge=DEFLECTION_MIN_UM, le=DEFLECTION_MAX_UM)
    psd_V: float = num(ge=-10.24, le=10.24)
    psd_sd_V: float = num(ge=0, le=10.24)
    samples: int = num(ge=1, le=10**7)


@dataclass(frozen=True)
class PsdCalibration:
    format: Literal["vo2rig-psd-calibration"]
    format_version: int
    rig_id: str
    created: str  # ISO 8601, UTC
    recording: str  # run id of the recording the points were averaged from
    sensitivity_V_per_um: float = num(ge=1e-4, le=100)  # the same bounds as channels.psd
    offset_V: float = num(ge=-10.24, le=10.24)
    points: tuple[PsdPoint, ...] = num(min_items=2, max_items=2)


def load_psd_calibration(path: str | os.PathLike[str]) -> PsdCalibration:
    source = str(path)
    data, _ = read_yaml(path, missing="PSD calibration file not found (run `vo2rig "
                        "calibrate-psd`)")
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        got = data.get("format") if isinstance(data, dict) else type(data).__name__
        raise ConfigError(source, "format", f"expected {FORMAT!r} (a vo2rig PSD calibration "
                          f"file), got {got!r}")
    version = data.get("format_version")
    if isinstance(version, bool) or version != FORMAT_VERSION:
        raise ConfigError(source, "format_version", f"expected {FORMAT_VERSION} (the version "
                          f"this vo2rig reads), got {version!r}")
    cal = build(PsdCalibration, data, source)
    a, b = cal.points
    if a.deflection_um == b.deflection_um:
        raise ConfigError(source, "points", "expected two different deflections")
    return cal


def save_psd_calibration(path: str | os.PathLike[str], cal: PsdCalibration) -> Path:
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    data: Any = to_plain(cal)
    tmp = target.with_name(f".{target.name}.tmp")
    tmp.write_text(_HEADER + yaml.safe_dump(data, sort_keys=False, default_flow_style=None))
    os.replace(tmp, target)
    return target


def calibrated_channels(channels: ChannelsConfig, resolve: Any) -> ChannelsConfig:
    """The channel conversions with the PSD calibration file applied, if the config names one.

    `resolve` turns the configured (possibly relative) path into a Path."""
    name = channels.psd.calibration_file
    if name is None:
        return channels
    cal = load_psd_calibration(resolve(name))
    psd = dataclasses.replace(channels.psd, sensitivity_V_per_um=cal.sensitivity_V_per_um,
                              offset_V=cal.offset_V)
    return dataclasses.replace(channels, psd=psd)
