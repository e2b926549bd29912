"""`vo2rig init` and the lookups: a rig directory of the lab's own, the package's defaults
behind it, and every "not found" naming the places it tried."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from vo2rig.cli.main import main
from vo2rig.config.builtin import defaults_dir
from vo2rig.config.rig import load_config
from vo2rig.config.schema import ConfigError
from vo2rig.drivers.config import driver_class
from vo2rig.drivers.registry import describe
from vo2rig.experiments import definitions as defs


@pytest.fixture
def empty(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("VO2RIG_CONFIG", raising=False)
    monkeypatch.setattr("vo2rig.config.rig._noted", False)
    monkeypatch.setattr("vo2rig.config.rig.DEFAULT_LOCATIONS",
                        (Path("rig.yaml"), Path("config/rig.yaml"), tmp_path / "etc-rig.yaml"))
    return tmp_path


def _main(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    try:
        rc = main(args)
    except SystemExit as exc:
        rc = int(exc.code or 0)
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_no_config_anywhere_is_the_builtin_rig_said_once(
        empty: Path, capsys: pytest.CaptureFixture[str]) -> None:
    loaded = load_config()
    assert loaded.builtin and loaded.path == defaults_dir() / "rig.yaml"
    load_config()
    err = capsys.readouterr().err
    assert err.count("using the built-in simulated rig") == 1
    assert "./rig.yaml, ./config/rig.yaml" in err  # the places it looked, in order
    with pytest.raises(ConfigError, match="would be written into the built-in") as exc:
        loaded.writable("models/self_sensing.yaml", "the self-sensing model")
    assert "vo2rig init DIR" in str(exc.value) and not str(exc.value).startswith("vo2rig:")


def test_the_lookup_order(empty: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (empty / "config").mkdir()
    text = (defaults_dir() / "rig.yaml").read_text()
    (empty / "config" / "rig.yaml").write_text(text.replace("rig_id: sim-rig", "rig_id: b"))
    assert load_config().rig.rig_id == "b"
    (empty / "rig.yaml").write_text(text.replace("rig_id: sim-rig", "rig_id: a"))
    assert load_config().rig.rig_id == "a"  # ./rig.yaml before ./config/rig.yaml
    (empty / "env.yaml").write_text(text.replace("rig_id: sim-rig", "rig_id: env"))
    monkeypatch.setenv("VO2RIG_CONFIG", str(empty / "env.yaml"))
    assert load_config().rig.rig_id == "env"
    assert not load_config("config/rig.yaml").builtin


@pytest.mark.parametrize("driver", ["sim", "visa", "nidaqmx", "serial"])
def test_init_writes_a_rig_directory_check_config_accepts(
        empty: Path, capsys: pytest.CaptureFixture[str], driver: str) -> None:
    rc, out, _ = _main(["init", "lab", "--driver", driver], capsys)
    assert rc == 0, out
    lab = empty / "lab"
    assert sorted(p.name for p in lab.iterdir()) == ["controllers", "experiments", "models",
                                                     "rig.yaml"]
    assert sorted(p.name for p in (lab / "experiments").glob("*.yaml")) == sorted(
        p.name for p in (defaults_dir() / "experiments").glob("*.yaml"))
    rc, out, err = _main(["check-config", "--config", str(lab / "rig.yaml")], capsys)
    assert rc == 0 and ": ok (rig lab, driver " + driver in out, err
    assert ("edit before the first run" in err) == (driver != "sim")
    # every option of the driver's Options class is written out and commented from it
    text = (lab / "rig.yaml").read_text()
    options = yaml.safe_load(text)["driver"]["options"]
    block = text[text.index("\ndriver:"):text.index("\nchannels:")]
    for info in describe(driver_class(driver, None).Options):
        assert info.key in options
        line = next(line for line in block.splitlines()
                    if line.strip().startswith(f"{info.key}:"))
        assert "#" in line and info.type.split("[")[0] in line
        if info.doc:
            assert info.doc in block


def test_init_never_overwrites(empty: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (empty / "lab").mkdir()
    (empty / "lab" / "rig.yaml").write_text("mine\n")
    rc, _, err = _main(["init", "lab"], capsys)
    assert rc == 1 and "already holds rig.yaml" in err and "nothing written" in err
    assert (empty / "lab" / "rig.yaml").read_text() == "mine\n"
    assert not (empty / "lab" / "experiments").exists()


def test_a_rigs_own_experiment_wins_and_listings_say_where_from(
        empty: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _main(["init", "lab"], capsys)
    lab = empty / "lab"
    (lab / "experiments" / "multisine.yaml").unlink()
    step = (lab / "experiments" / "step.yaml")
    step.write_text(step.read_text().replace("description:", "description: MINE", 1))
    rc, out, _ = _main(["experiments", "--config", str(lab / "rig.yaml"), "--json"], capsys)
    rows = {r["name"]: r for r in json.loads(out)["experiments"]}
    assert rows["step"]["origin"] == "rig" and rows["step"]["description"].startswith("MINE")
    assert rows["multisine"]["origin"] == "built-in"
    rc, out, _ = _main(["controllers", "--config", str(lab / "rig.yaml"), "--json"], capsys)
    ctrl = {r["name"]: r for r in json.loads(out)["controllers"]}
    assert ctrl["hinf"]["origin"] == "built-in" and ctrl["pid"]["origin"] == "config"


def test_every_not_found_names_the_places_tried(empty: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    _main(["init", "lab"], capsys)
    lab = empty / "lab"
    loaded = load_config(lab / "rig.yaml")
    # an experiment: the rig's directory and the package's
    with pytest.raises(defs.UnknownExperiment) as exc:
        defs.load_experiment(defs.experiments_dir(loaded.path), "nope")
    assert str(lab / "experiments") in str(exc.value)
    assert str(defaults_dir() / "experiments") in str(exc.value)
    # a controller: both directories
    from vo2rig.control.store import find_controller

    dirs = (lab / "controllers", lab / "elsewhere")
    with pytest.raises(ConfigError, match="no saved controller 'hinf'") as exc2:
        find_controller(loaded.rig.control, "hinf", dirs)
    assert all(str(d) in str(exc2.value) for d in dirs)
    # a plant family
    from vo2rig.plant.family import find_family

    with pytest.raises(ConfigError, match="unknown plant family 'nope'") as exc3:
        find_family("nope", lab)
    assert str(lab / "families") in str(exc3.value)
    assert str(defaults_dir() / "families") in str(exc3.value)
    # the self-sensing model: beside the config only, and said so
    rc, _, err = _main(["simulate", "step", "--config", str(lab / "rig.yaml")], capsys)
    assert rc == 2 and str(lab / "models" / "self_sensing.yaml") in err
    assert "never taken from elsewhere" in err
