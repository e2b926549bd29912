"""`make_law` and the saved-controller files: every way a file can be wrong is a ConfigError."""

from __future__ import annotations

import dataclasses
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest
import yaml

from vo2rig.config.schema import ConfigError
from vo2rig.control.config import CONTROLLER_NAMES, PAPER_CONTROLLERS, ControlConfig
from vo2rig.control.factory import make_law
from vo2rig.control.laws import PidLaw, StateSpaceLaw


@pytest.fixture()
def files(synth_dir: Path, tmp_path: Path) -> Path:
    d = tmp_path / "controllers"
    shutil.copytree(synth_dir, d)
    return d


def test_names_and_types(cfg: ControlConfig, files: Path) -> None:
    assert CONTROLLER_NAMES == ("pid", "hinf-paper", "hinf", "hinf-integral", "cascade")
    assert CONTROLLER_NAMES[:4] == PAPER_CONTROLLERS
    assert isinstance(make_law("pid", cfg, 0.125), PidLaw)
    for name in PAPER_CONTROLLERS[1:]:
        assert isinstance(make_law(name, cfg, 0.125, controllers_dir=files), StateSpaceLaw)


def test_unknown_name(cfg: ControlConfig) -> None:
    with pytest.raises(ConfigError, match="unknown controller 'lqg'"):
        make_law("lqg", cfg, 0.125)


def test_missing_file_names_the_file(cfg: ControlConfig, tmp_path: Path) -> None:
    with pytest.raises(ConfigError) as exc:
        make_law("hinf", cfg, 0.125, controllers_dir=tmp_path)
    assert str(tmp_path / "hinf.yaml") in str(exc.value)
    assert "vo2rig design --controller hinf" in str(exc.value)


def _edit(path: Path, fn: Callable[[dict], object]) -> None:
    body = yaml.safe_load(path.read_text())
    fn(body)
    path.write_text(yaml.safe_dump(body))


@pytest.mark.parametrize(
    "damage, match",
    [
        (lambda p: p.write_text("format: [unclosed\n"), "invalid YAML: line 2"),
        (lambda p: p.write_text("- just\n- a list\n"), "not a controller file"),
        (lambda p: p.write_bytes(b"\xff\xfe\x00garbage"), "cannot read"),
        (lambda p: _edit(p, lambda b: b.update(format="other/2")), "format"),
        (lambda p: _edit(p, lambda b: b.update(controller="pid")), "controller"),
        (lambda p: _edit(p, lambda b: b["discrete"]["A"][0].__setitem__(0, 0.5)), "checksum"),
        (lambda p: _edit(p, lambda b: b.pop("discrete")), "discrete"),
        (lambda p: p.write_text(p.read_text()[: len(p.read_text()) // 2]),
         "invalid YAML|checksum"),
    ],
)
def test_corrupted_file(
    cfg: ControlConfig, files: Path, damage: Callable[[Path], object], match: str
) -> None:
    path = files / "hinf.yaml"
    damage(path)
    with pytest.raises(ConfigError, match=match) as exc:
        make_law("hinf", cfg, 0.125, controllers_dir=files)
    assert str(path) in str(exc.value)


def test_wrong_sample_time(cfg: ControlConfig, files: Path) -> None:
    with pytest.raises(ConfigError, match="built for 0.125 s, but the loop runs at 0.1 s"):
        make_law("hinf-integral", cfg, 0.1, controllers_dir=files)


def test_wrong_method(cfg: ControlConfig, files: Path) -> None:
    c = dataclasses.replace(cfg, discretisation=dataclasses.replace(cfg.discretisation,
                                                                    method="zoh"))
    with pytest.raises(ConfigError, match="discretised by 'tustin'"):
        make_law("hinf", c, 0.125, controllers_dir=files)


def test_stale_design(cfg: ControlConfig, files: Path) -> None:
    w = dataclasses.replace(cfg.weights, we=dataclasses.replace(cfg.weights.we, gain=0.2))
    with pytest.raises(ConfigError, match="different design config"):
        make_law("hinf", dataclasses.replace(cfg, weights=w), 0.125, controllers_dir=files)


def test_pid_and_paper_need_no_files(cfg: ControlConfig, tmp_path: Path) -> None:
    for name in ("pid", "hinf-paper"):
        for dt in (0.1, 0.125):  # any loop period works: they are discretised from config
            law = make_law(name, cfg, dt, controllers_dir=tmp_path)
            assert law.describe()["sample_time_s"] == dt, (name, dt)
            law.reset(0.0)
            u = [law.step(1.0, 0.0) for _ in range(8)]
            # a positive error heats (negative current on this rig), more the longer it lasts
            assert u[-1] < u[1] < 0.0, (name, dt, u)
    assert list(tmp_path.iterdir()) == []  # nothing read, nothing written
