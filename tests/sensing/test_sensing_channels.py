"""Raw channel conversions: Callendar-Van Dusen, the film divider, the PSD."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from vo2rig.sensing.channels import (
    divider_resistance,
    divider_voltage,
    psd_deflection,
    psd_voltage,
    rtd_resistance,
    rtd_temperature,
)
from vo2rig.sensing.config import DividerConfig, PsdConfig, RtdConfig


def test_pt100_reference_points() -> None:
    cfg = RtdConfig()
    assert rtd_resistance(cfg, 0.0) == pytest.approx(100.0)
    assert rtd_resistance(cfg, 100.0) == pytest.approx(138.5055, abs=1e-3)  # IEC 60751 table
    assert rtd_resistance(cfg, -100.0) == pytest.approx(60.2558, abs=1e-3)


@given(st.floats(min_value=-150.0, max_value=400.0))
def test_callendar_van_dusen_round_trip(t: float) -> None:
    cfg = RtdConfig()
    assert rtd_temperature(cfg, rtd_resistance(cfg, t)) == pytest.approx(t, abs=1e-9)


@given(st.floats(min_value=100.0, max_value=1e7))
def test_divider_round_trip(r: float) -> None:
    cfg = DividerConfig()
    assert divider_resistance(cfg, divider_voltage(cfg, r)) == pytest.approx(r, rel=1e-9)


def test_divider_open_and_short() -> None:
    cfg = DividerConfig()
    assert divider_resistance(cfg, cfg.excitation_V) == math.inf
    assert divider_resistance(cfg, 0.0) == 0.0


def test_psd_scale_matches_paper() -> None:
    cfg = PsdConfig()
    assert psd_voltage(cfg, 70.0) - psd_voltage(cfg, 0.0) == pytest.approx(7.77)
    assert psd_deflection(cfg, psd_voltage(cfg, 12.3)) == pytest.approx(12.3)
