"""Controller files are reproducible: canonical numbers, rewritten only when the controller is."""

from __future__ import annotations

import dataclasses
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml

from vo2rig.control.config import ControlConfig
from vo2rig.control.design import design
from vo2rig.control.store import DIGITS, canonical, load_controller, save_controller


def _saved(cfg: ControlConfig, synth_dir: Path, tmp_path: Path) -> Path:
    d = tmp_path / "controllers"
    d.mkdir()
    shutil.copy(synth_dir / "hinf.yaml", d / "hinf.yaml")
    return d / "hinf.yaml"


def test_numbers_are_canonical() -> None:
    assert canonical(0.1 + 0.2) == 0.3
    assert canonical(-0.0) == 0.0 and str(canonical(-0.0)) == "0.0"
    assert canonical(1.0 / 3.0) == float("0." + "3" * DIGITS)
    assert canonical(123456789.123456789) == 123456789.123


def test_the_same_controller_leaves_the_file_untouched(
    cfg: ControlConfig, synth_dir: Path, tmp_path: Path
) -> None:
    path = _saved(cfg, synth_dir, tmp_path)
    before = path.read_bytes()
    cont, disc, prov = load_controller(path, "hinf", cfg, cfg.sample_time_s)
    prov = {k: v for k, v in prov.items() if k != "created_utc"}
    # the same numbers, up to noise far below the 12 digits written
    noisy = dataclasses.replace(disc, B=disc.B * (1.0 + 1e-13))
    assert save_controller(path, "hinf", cont, noisy, prov) is False
    assert path.read_bytes() == before


def test_a_changed_controller_is_written_with_a_new_date(
    cfg: ControlConfig, synth_dir: Path, tmp_path: Path
) -> None:
    path = _saved(cfg, synth_dir, tmp_path)
    old = yaml.safe_load(path.read_text())
    cont, disc, prov = load_controller(path, "hinf", cfg, cfg.sample_time_s)
    prov = {k: v for k, v in prov.items() if k != "created_utc"}
    changed = dataclasses.replace(disc, B=disc.B * (1.0 + 1e-6))
    assert save_controller(path, "hinf", cont, changed, prov) is True
    new = yaml.safe_load(path.read_text())
    assert new["discrete"]["B"] != old["discrete"]["B"]
    assert "created_utc" in new["provenance"]
    _, loaded, _ = load_controller(path, "hinf", cfg, cfg.sample_time_s)  # still a valid file
    assert np.allclose(loaded.B, changed.B, rtol=1e-11)


def test_a_file_holding_anything_else_is_written_anew(cfg: ControlConfig, synth_dir: Path,
                                        tmp_path: Path) -> None:
    path = _saved(cfg, synth_dir, tmp_path)
    cont, disc, prov = load_controller(path, "hinf", cfg, cfg.sample_time_s)
    path.write_text(path.read_text().replace("controller: hinf", "controller: hinf\nextra: 1"))
    assert save_controller(path, "hinf", cont, disc, prov) is True
    load_controller(path, "hinf", cfg, cfg.sample_time_s)


@pytest.mark.slow
def test_design_twice_gives_the_same_bytes(synth_dir: Path, tmp_path: Path) -> None:
    """A second synthesis of the same design leaves the file as the first one wrote it."""
    path = _saved(ControlConfig(), synth_dir, tmp_path)
    before = path.read_bytes()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = design("hinf", ControlConfig(), controllers_dir=path.parent)
    assert result.report["file_written"] is False
    assert path.read_bytes() == before
    assert b"synthesis_time_s" not in before
