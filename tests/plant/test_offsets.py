"""Static sensor errors of the simulated rig (`plant.offsets`)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from vo2rig.config.rig import load_config
from vo2rig.plant.config import OffsetsConfig
from vo2rig.plant.rig import SimRig
from vo2rig.sensing.channels import psd_deflection, rtd_temperature
from vo2rig.sensing.raw import RawSample

RIG = load_config(Path(__file__).resolve().parents[2] / "config" / "rig.yaml").rig


def _samples(offsets: OffsetsConfig, n: int = 40) -> list[tuple[float, float, float]]:
    plant = dataclasses.replace(RIG.plant, offsets=offsets)
    rig = SimRig(plant, RIG.channels, seed=3)
    rig.reset()
    rig.set_current(-0.5)
    out = []
    for k in range(n):
        rig.advance_to(0.125 * k)
        s = rig.sample(RawSample())
        out.append((s.film_V, s.psd_V, s.rtd_ohm))
    return out


def test_zero_offsets_are_the_rig_bit_for_bit() -> None:
    assert RIG.plant.offsets == OffsetsConfig()
    assert _samples(OffsetsConfig()) == _samples(OffsetsConfig(0.0, 0.0, 0.0))


def test_each_offset_moves_its_channel_only() -> None:
    base = _samples(OffsetsConfig())
    rtd = _samples(OffsetsConfig(rtd_C=0.5))
    psd = _samples(OffsetsConfig(psd_um=1.0))
    film = _samples(OffsetsConfig(film_V=2e-3))
    ch = RIG.channels
    for b, r, p, f in zip(base, rtd, psd, film, strict=True):
        assert rtd_temperature(ch.rtd, r[2]) - rtd_temperature(ch.rtd, b[2]) == pytest.approx(
            0.5, abs=2e-3)
        assert (r[0], r[1]) == (b[0], b[1])
        assert psd_deflection(ch.psd, p[1]) - psd_deflection(ch.psd, b[1]) == pytest.approx(
            1.0, abs=3e-3)  # within an ADC step (2.7 nm)
        assert (p[0], p[2]) == (b[0], b[2])
        assert f[0] - b[0] == pytest.approx(2e-3, abs=1.3e-4)
        assert (f[1], f[2]) == (b[1], b[2])
