"""The `control:` config section: defaults are the paper's setup; bad values are rejected."""

from __future__ import annotations

from pathlib import Path

import pytest

from vo2rig.config.schema import ConfigError, to_plain
from vo2rig.control.config import ControlConfig, build_control_config, load_control_config


def test_empty_section_is_the_papers_setup() -> None:
    cfg = build_control_config({}, "rig.yaml")
    assert cfg == ControlConfig()
    assert build_control_config(None, "rig.yaml") == cfg
    m, w, p = cfg.model, cfg.weights, cfg.pid
    assert (m.gain_C_per_A, m.tau_s, m.tau_uncertainty, m.dead_time_s, m.kc_um_per_C) == (
        50.0, 25.0, 0.2, 0.375, 5.9)
    assert (w.wu.gain, w.wu.zeros_rad_s, w.wu.poles_rad_s) == (0.12, (1.0,), (10.0,))
    assert (w.wd.gain, w.wd.zeros_rad_s, w.wd.poles_rad_s) == (0.1, (2.0,), (1.0,))
    assert (w.we.gain, w.we.zeros_rad_s, w.we.poles_rad_s) == (0.09, (), (10.0,))
    assert (w.wn1.gain, w.wn1.poles_rad_s) == (0.002, (100.0,)) and w.wn2 == w.wn1
    assert cfg.hinf_paper.gain == -918.0 and (-40830.0, 0.0) in cfg.hinf_paper.poles
    assert (p.kp, p.ki, p.kd) == (0.059, 0.004, 0.0136)
    assert cfg.sample_time_s == 0.125 and not cfg.feedforward.enabled


def test_roundtrip_through_plain_data() -> None:
    cfg = ControlConfig()
    assert build_control_config(to_plain(cfg), "x") == cfg


@pytest.mark.parametrize(
    "data, where",
    [
        ({"pid": {"kp": -1}}, "control.pid.kp"),
        ({"model": {"tau_s": "fast"}}, "control.model.tau_s"),
        ({"discretisation": {"method": "euler"}}, "control.discretisation.method"),
        ({"limits": {"min_A": 1.0, "max_A": 0.5}}, "control.limits"),
        ({"weights": {"we": {"zeros_rad_s": [1, 2]}}}, "control.weights.we"),
        ({"hinf_paper": {"poles": [[1.0, 0.0]]}}, "control.hinf_paper"),
        ({"hinf_integral": {"pole_rad_s": 1.0, "corner_rad_s": 0.1}}, "control.hinf_integral"),
        ({"controler": "pid"}, "control.controler"),
        ({"feedforward": {"curve": {"deflection_um": [0, 1], "temperature_C": [1]}}},
         "control.feedforward.curve"),
    ],
)
def test_bad_values_name_the_key(data: dict, where: str) -> None:
    with pytest.raises(ConfigError) as exc:
        build_control_config(data, "config/rig.yaml")
    assert str(exc.value).startswith(f"config/rig.yaml: {where}")


def test_load_from_rig_file(tmp_path: Path) -> None:
    f = tmp_path / "rig.yaml"
    f.write_text("plant: {anything: 1}\ncontrol:\n  pid: {kp: 0.07}\n")
    assert load_control_config(f).pid.kp == 0.07
    f.write_text("plant: {anything: 1}\n")
    assert load_control_config(f) == ControlConfig()
    with pytest.raises(ConfigError, match="no such file"):
        load_control_config(tmp_path / "none.yaml")
    assert load_control_config(tmp_path / "none.yaml", missing_ok=True) == ControlConfig()
    f.write_text("control: [1, 2\n")
    with pytest.raises(ConfigError, match=r"invalid YAML: line 2, column 1"):
        load_control_config(f)
