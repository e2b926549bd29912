"""`vo2rig design`: the JSON contract, saved files, errors, plots."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from vo2rig.cli import design as design_cli
from vo2rig.cli.errors import EXIT_FAILURE, EXIT_UNKNOWN, CliError
from vo2rig.control.config import ControlConfig
from vo2rig.control.factory import make_law

KEYS = {"controller", "gamma", "m11_hinf", "mu_peak", "nominal_performance", "gain_margin_db",
        "phase_margin_deg", "discrete", "closed_loop_max_pole_abs",
        "closed_loop_max_pole_abs_worst_delta"}


@pytest.fixture(autouse=True)
def _no_rig_config(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Hermetic: no rig config is found, so `design` uses the paper's defaults."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("VO2RIG_CONFIG", raising=False)


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    parser = argparse.ArgumentParser(prog="vo2rig")
    design_cli.register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    code = args.func(args)
    return code, capsys.readouterr().out


@pytest.mark.slow
def test_paper_controller_json(capsys: pytest.CaptureFixture[str]) -> None:
    code, out = _run(["design", "--controller", "hinf-paper", "--json"], capsys)
    assert code == 0
    r = json.loads(out)
    assert r.keys() >= KEYS and r["controller"] == "hinf-paper" and r["gamma"] is None
    assert 0.23 <= r["m11_hinf"] <= 0.29 and 0.28 <= r["mu_peak"] <= 0.36
    d = r["discrete"]
    assert {"method", "sample_time_s", "num", "den", "max_pole_abs"} <= d.keys()
    assert d["method"] == "tustin" and d["sample_time_s"] == 0.125 and d["den"][0] == 1.0
    assert r["closed_loop_max_pole_abs_worst_delta"] < 0.995


@pytest.mark.slow
def test_discrete_tf_closes_the_loop_as_reported(capsys: pytest.CaptureFixture[str]) -> None:
    """Anyone can close the loop with `discrete`: b z^-3/(z - a) with the JSON num/den."""
    _, out = _run(["design", "--controller", "pid", "--json"], capsys)
    r = json.loads(out)
    num, den = np.array(r["discrete"]["num"]), np.array(r["discrete"]["den"])
    a = np.exp(-0.125 / 25)
    b = -50 * 5.9 * (1 - a)
    gp_num, gp_den = np.array([b]), np.polymul([1, -a], [1, 0, 0, 0])
    char = np.polyadd(np.polymul(den, gp_den), np.polymul(num, gp_num))
    assert np.max(np.abs(np.roots(char))) == pytest.approx(r["closed_loop_max_pole_abs"],
                                                            abs=1e-6)
    # the sign as applied: a positive error gives a negative (heating) current at DC
    assert np.polyval(num, 1.0001) / np.polyval(den, 1.0001) < 0


@pytest.mark.slow
def test_synthesis_saves_a_loadable_controller(capsys: pytest.CaptureFixture[str],
                                               tmp_path: Path) -> None:
    code, out = _run(["design", "--controller", "hinf", "--json",
                      "--controllers-dir", str(tmp_path), "--plot", str(tmp_path / "h.png")],
                     capsys)
    r = json.loads(out)
    assert code == 0 and 0.11 <= r["gamma"] <= 0.125
    assert Path(r["saved_to"]) == tmp_path / "hinf.yaml"
    assert (tmp_path / "h.png").stat().st_size > 10_000
    law = make_law("hinf", ControlConfig(), 0.125, controllers_dir=tmp_path)
    assert law.describe()["num"] == pytest.approx(r["discrete"]["num"], rel=1e-12)


@pytest.mark.slow
def test_controllers_go_next_to_the_config(capsys: pytest.CaptureFixture[str],
                                           tmp_path: Path) -> None:
    rig = tmp_path / "etc" / "rig.yaml"
    rig.parent.mkdir()
    rig.write_text("loop: {period_s: 0.125}\ncontrol:\n  controllers_dir: ctl\n")
    _, out = _run(["design", "--controller", "hinf-integral", "--json", "--config", str(rig)],
                  capsys)
    assert Path(json.loads(out)["saved_to"]) == tmp_path / "etc" / "ctl" / "hinf-integral.yaml"
    # with no config at all: the built-in rig (the paper's setup); a design that saves is
    # refused (the package's files are not a rig's), one that does not save runs
    from vo2rig.config.builtin import defaults_dir
    from vo2rig.config.schema import ConfigError

    before = (defaults_dir() / "controllers" / "hinf.yaml").read_bytes()
    with pytest.raises(ConfigError, match="vo2rig init DIR"):
        _run(["design", "--controller", "hinf", "--json"], capsys)
    assert (defaults_dir() / "controllers" / "hinf.yaml").read_bytes() == before
    _, out = _run(["design", "--controller", "pid", "--json"], capsys)
    assert json.loads(out)["controller"] == "pid"
    assert list(tmp_path.iterdir()) == [tmp_path / "etc"]


@pytest.mark.slow
def test_text_summary(capsys: pytest.CaptureFixture[str]) -> None:
    code, out = _run(["design", "--controller", "hinf-paper"], capsys)
    assert code == 0 and "controller hinf-paper" in out and "(paper 0.26)" in out


def test_unknown_controller(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(CliError) as exc:
        _run(["design", "--controller", "lqr"], capsys)
    assert exc.value.exit_code == EXIT_UNKNOWN


def test_synthesis_timeout_is_a_clear_error(capsys: pytest.CaptureFixture[str],
                                            tmp_path: Path) -> None:
    cfg = tmp_path / "rig.yaml"
    cfg.write_text("control:\n  synthesis: {timeout_s: 0.001}\n")
    with pytest.raises(CliError, match="did not finish within 0.001 s") as exc:
        _run(["design", "--controller", "hinf", "--config", str(cfg),
              "--controllers-dir", str(tmp_path)], capsys)
    assert exc.value.exit_code == EXIT_FAILURE
    assert not (tmp_path / "hinf.yaml").exists()


def test_synthesis_failure_is_a_clear_error(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    import control

    def broken(*a: object, **k: object) -> None:
        raise ValueError("The controller is not admissible")

    monkeypatch.setattr(control, "hinfsyn", broken)  # inherited by the forked worker
    with pytest.raises(CliError, match="synthesis failed: ValueError: The controller is not"):
        _run(["design", "--controller", "hinf-integral", "--controllers-dir", str(tmp_path)],
             capsys)


def test_missing_explicit_config_is_an_error(capsys: pytest.CaptureFixture[str],
                                             tmp_path: Path) -> None:
    from vo2rig.config.schema import ConfigError

    with pytest.raises(ConfigError, match="file not found"):
        _run(["design", "--controller", "pid", "--config", str(tmp_path / "x.yaml")], capsys)
