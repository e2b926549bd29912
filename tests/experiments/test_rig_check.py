"""`vo2rig rig-check`: passes on the simulated rig, names the fault on a miswired one, and
every path (done, failed check, Ctrl-C, driver error, exception) ends at zero current."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
import yaml

from vo2rig.cli.main import main
from vo2rig.clock import VirtualClock
from vo2rig.config.rig import load_config
from vo2rig.drivers.base import DriverError, Health, RawSample
from vo2rig.drivers.sim import SimDriver
from vo2rig.experiments.rigcheck import rig_check

pytestmark = pytest.mark.slow  # each builds the simulated rig (its Everett tables)

REPO = Path(__file__).resolve().parents[2]


def _config(tmp: Path, **thermal: Any) -> Path:
    data = yaml.safe_load((REPO / "config" / "rig.yaml").read_text())
    data["plant"]["thermal"].update(thermal)
    faults = thermal.pop("faults", None)
    if faults:
        data["plant"]["thermal"].pop("faults")
        data["driver"].setdefault("options", {})["faults"] = faults
    path = tmp / "rig.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


class Spy:
    """A driver around the simulated rig that can raise on a chosen read or drop writes."""

    def __init__(self, inner: SimDriver, raise_at: int | None = None,
                 exc: BaseException | None = None, dead: bool = False) -> None:
        self.inner, self.raise_at, self.exc, self.dead = inner, raise_at, exc, dead
        self.reads = 0
        self.writes: list[float] = []
        self.safe_calls = 0

    def open(self) -> None:
        self.inner.open()

    def read(self) -> RawSample:
        self.reads += 1
        if self.reads == self.raise_at and self.exc is not None:
            raise self.exc
        return self.inner.read()

    def write(self, current_A: float) -> None:
        self.writes.append(current_A)
        self.inner.write(0.0 if self.dead else current_A)

    def safe(self) -> None:
        self.safe_calls += 1
        self.inner.safe()

    def close(self) -> None:
        self.inner.close()

    def health(self) -> Health:
        return self.inner.health()

    @property
    def current_A(self) -> float:
        return self.inner.rig.thermal.current_A


def _spy(cfg: Path, **kw: Any) -> tuple[Any, Spy, VirtualClock]:
    loaded = load_config(cfg)
    clock = VirtualClock()
    rig = loaded.rig
    inner = SimDriver(rig.driver.options, rig.plant, rig.channels, clock)
    return loaded, Spy(inner, **kw), clock


def test_passes_on_the_simulated_rig(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["rig-check", "--pulse", "--json",
                 "--config", str(REPO / "config" / "rig.yaml")]) == 0
    rep = json.loads(capsys.readouterr().out)
    print(json.dumps(rep["pulse"]))
    assert rep["ok"] and rep["clock"] == "virtual"
    names = [c["name"] for c in rep["checks"]]
    assert {"film resistance", "PSD", "RTD", "RTD noise", "pulse: RTD rises",
            "pulse: film resistance falls", "pulse: back to zero current"} <= set(names)
    assert rep["pulse"]["rise_C"] > 5 and rep["pulse"]["resistance_change"] < -0.05


def test_without_pulse_writes_only_zero(tmp_path: Path) -> None:
    loaded, spy, clock = _spy(REPO / "config" / "rig.yaml")
    rep = rig_check(loaded, driver=spy, clock=clock)
    assert rep.ok and rep.pulse is None and set(spy.writes) == {0.0}


def test_fails_naming_the_inverted_current_sign(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    cfg = _config(tmp_path, reversed_wiring=True)
    assert main(["rig-check", "--pulse", "--config", str(cfg)]) == 1
    out = capsys.readouterr().out
    print(out)
    assert "FAIL  pulse: RTD rises" in out
    assert "the current sign is inverted" in out and "swap the Peltier's leads" in out
    assert "ok    pulse: back to zero current" in out


def test_dead_source_is_named(tmp_path: Path) -> None:
    loaded, spy, clock = _spy(REPO / "config" / "rig.yaml", dead=True)
    rep = rig_check(loaded, pulse=True, driver=spy, clock=clock)
    bad = {c.name: c.message for c in rep.checks if not c.ok}
    assert "dead source" in bad["pulse: source drives"]
    assert "no heat reaches the stage" in bad["pulse: RTD rises"]
    assert spy.current_A == 0.0


@pytest.mark.parametrize("exc", [KeyboardInterrupt(), DriverError("link lost"),
                                 RuntimeError("bug")], ids=["ctrl-c", "driver-error", "bug"])
def test_every_exit_mid_pulse_leaves_zero_current(exc: BaseException) -> None:
    loaded, spy, clock = _spy(REPO / "config" / "rig.yaml", raise_at=24 + 40, exc=exc)
    with pytest.raises(type(exc)):
        rig_check(loaded, pulse=True, driver=spy, clock=clock)
    assert min(spy.writes) < -0.2  # it was mid-pulse
    assert spy.safe_calls >= 1 and spy.current_A == 0.0


def test_driver_fault_through_the_cli_is_one_message(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    cfg = _config(tmp_path, faults=[{"kind": "disconnect", "at_read": 60}])
    assert main(["rig-check", "--pulse", "--config", str(cfg)]) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err and "vo2rig:" in err


def test_over_temperature_stops_the_pulse(tmp_path: Path) -> None:
    # the RTD reads 140 ohm (~104 C) from mid-pulse on: the pulse stops, zero at once
    cfg = _config(tmp_path, faults=[{"kind": "hot", "at_read": 60, "reads": 10**6,
                                     "value": 140.0}])
    rep = rig_check(load_config(cfg), pulse=True)
    bad = {c.name: c.value for c in rep.checks if not c.ok}
    assert "over-temperature" in bad["pulse"]
    assert rep.pulse is not None and rep.pulse["stopped"].startswith("over-temperature")


def test_open_film_fails_and_no_pulse_is_applied(tmp_path: Path) -> None:
    cfg = _config(tmp_path, faults=[{"kind": "open", "at_read": 0, "reads": 10**6}])
    rep = rig_check(load_config(cfg), pulse=True)
    bad = {c.name: c.message for c in rep.checks if not c.ok}
    assert "the film reads open" in bad["film resistance"]
    assert bad["pulse"].startswith("the channels failed") and rep.pulse is None
