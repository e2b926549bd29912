"""Strict config loading: every kind of bad input gets one exact message."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vo2rig.bridge.config import SerialDriverConfig
from vo2rig.config.rig import RigConfig, find_config, load_config
from vo2rig.config.schema import ConfigError, build, to_plain

from _hypothesis_budget import examples

_REPO = Path(__file__).resolve().parents[2]


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "rig.yaml"
    p.write_text(text)
    return p


def _error(tmp_path: Path, text: str) -> str:
    with pytest.raises(ConfigError) as info:
        load_config(_write(tmp_path, text))
    return str(info.value)


def test_default_config_loads(repo: Path) -> None:
    loaded = load_config(repo / "config" / "rig.yaml")
    assert loaded.rig.loop.period_s == 0.125
    assert loaded.rig.plant.thermal.dead_time_s == 0.375


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("plant:\n  thermal:\n    tau_s: fast\n",
         "plant.thermal.tau_s: expected a number > 0 and <= 3600, got 'fast'"),
        ("plant:\n  thermal:\n    tau_s: -3\n",
         "plant.thermal.tau_s: expected a number > 0 and <= 3600, got -3"),
        ("plant:\n  thermal:\n    delta_heating: 2\n",
         "plant.thermal.delta_heating: expected a number >= -1 and <= 1, got 2"),
        ("rig_id: 5\n", "rig_id: expected a string, got 5"),
        ("plant: {seed: 1.5}\n", "plant.seed: expected an integer >= 0 and <= 4294967295, got 1.5"),
        ("plant: {seed: true}\n",
         "plant.seed: expected an integer >= 0 and <= 4294967295, got True"),
        ("driver: {type: usb}\n", "driver.type: no driver 'usb' is installed (installed: "
         "'nidaqmx', 'python', 'serial', 'sim'; `vo2rig drivers` lists them)"),
        ("loop: 3\n", "loop: expected a mapping, got 3"),
        ("plant: {film: {structural: [{weight: -1}]}}\n",
         "plant.film.structural[0].weight: expected a number > 0 and <= 1000, got -1"),
        ("plant: {film: {structural: 4}}\n", "plant.film.structural: expected a list, got 4"),
        ("plant: {thermal: {tau_s: .nan}}\n",
         "plant.thermal.tau_s: expected a number > 0 and <= 3600, got nan"),
        ("loop: {period_s: 0.125}\nplant: {thermal: {internal_step_s: 0.1}}\n",
         "plant.thermal.internal_step_s: expected at most loop.period_s / 8 = 0.015625, got 0.1"),
        ("[1, 2]\n", "(top level): expected a mapping, got a list"),
    ],
)
def test_bad_values_name_file_key_and_expectation(tmp_path: Path, text: str, message: str) -> None:
    assert _error(tmp_path, text) == f"{tmp_path / 'rig.yaml'}: {message}"


def test_unknown_key_is_rejected_and_known_keys_listed(tmp_path: Path) -> None:
    msg = _error(tmp_path, "plant:\n  thermal:\n    tau: 3\n")
    assert msg.startswith(f"{tmp_path / 'rig.yaml'}: plant.thermal.tau: unknown key (expected")
    assert "tau_s" in msg


def test_missing_required_key(tmp_path: Path) -> None:
    from dataclasses import dataclass

    @dataclass(frozen=True)
    class Needs:
        port: str

    with pytest.raises(ConfigError, match=r"^f.yaml: driver.port: missing required key$"):
        build(Needs, {}, "f.yaml", "driver")


def test_invalid_yaml_names_line(tmp_path: Path) -> None:
    msg = _error(tmp_path, "loop: [1,\n")
    assert msg.startswith(f"{tmp_path / 'rig.yaml'}: invalid YAML: line 2, column 1")


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="file not found"):
        load_config(tmp_path / "absent.yaml")


def test_lookup_order(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("VO2RIG_CONFIG", str(tmp_path / "env.yaml"))
    assert find_config("explicit.yaml") == Path("explicit.yaml")
    assert find_config(None) == tmp_path / "env.yaml"
    monkeypatch.delenv("VO2RIG_CONFIG")
    monkeypatch.chdir(tmp_path)
    (tmp_path / "config").mkdir()
    (tmp_path / "config" / "rig.yaml").write_text("{}\n")
    assert find_config(None) == Path("config/rig.yaml")


def test_config_is_frozen(repo: Path) -> None:
    rig = load_config(repo / "config" / "rig.yaml").rig
    with pytest.raises(AttributeError):
        rig.loop.period_s = 1.0  # type: ignore[misc]


def test_round_trip_through_plain_data(repo: Path) -> None:
    rig = load_config(repo / "config" / "rig.yaml").rig
    assert build(RigConfig, to_plain(rig), "round-trip") == rig


_leaf = st.one_of(
    st.none(), st.booleans(), st.integers(-10, 10), st.floats(allow_nan=True),
    st.text(max_size=5), st.lists(st.integers(), max_size=2),
)


@pytest.mark.slow
@settings(max_examples=examples(150), suppress_health_check=[HealthCheck.too_slow], deadline=None)
@given(data=st.data())
def test_fuzzed_configs_load_or_fail_with_config_error(data: st.DataObject) -> None:
    """Replacing any one value with junk either still validates or raises ConfigError."""
    plain = to_plain(load_config(_REPO / "config" / "rig.yaml").rig)
    paths: list[tuple[dict, str]] = []

    def walk(node: object) -> None:
        if isinstance(node, dict):
            for k, v in node.items():
                paths.append((node, k))
                walk(v)
        elif isinstance(node, list):
            for v in node:
                walk(v)

    walk(plain)
    parent, key = data.draw(st.sampled_from(paths))
    parent[key] = data.draw(_leaf)
    try:
        build(RigConfig, yaml.safe_load(yaml.safe_dump(plain)), "fuzz.yaml")
    except ConfigError as exc:
        assert str(exc).startswith("fuzz.yaml: ")


@pytest.mark.subprocess
def test_check_config_exits_2_without_traceback(tmp_path: Path) -> None:
    bad = _write(tmp_path, "plant:\n  thermal:\n    tau_s: fast\n")
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    proc = subprocess.run(
        [sys.executable, "-m", "vo2rig", "check-config", "--config", str(bad)],
        capture_output=True, text=True, env=env, timeout=60,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip() == (
        f"vo2rig: {bad}: plant.thermal.tau_s: expected a number > 0 and <= 3600, got 'fast'"
    )
    good = subprocess.run(
        [sys.executable, "-m", "vo2rig", "check-config", "--config",
         str(Path(__file__).resolve().parents[2] / "config" / "rig.yaml")],
        capture_output=True, text=True, env=env, timeout=60,
    )
    assert good.returncode == 0, good.stderr


@pytest.mark.parametrize(
    ("driver", "loop", "message"),
    [
        ("{type: serial, options: {port: /dev/x, watchdog_s: 0.2}}", "{period_s: 0.125}",
         "driver.options.watchdog_s: expected at least 2 * loop.period_s = 0.25, got 0.2"),
        ("{type: serial, options: {port: /dev/x}}", "{period_s: 1.0, scheduler: {}}",
         "driver.options.watchdog_s: expected at least 2 * loop.period_s = 2, got 0.5"),
        ("{type: serial, options: {port: /dev/x, reply_timeout_s: 0.07}}", "{period_s: 0.125}",
         "driver.options.reply_timeout_s: expected less than loop.period_s / 2 = 0.0625 "
         "(two exchanges per tick), got 0.07"),
        ("{type: serial, options: {port: /dev/x, max_missed_ticks: 5}}", "{period_s: 0.125}",
         "driver.options.max_missed_ticks: expected at most driver.options.watchdog_s / "
         "loop.period_s = 4, got 5"),
    ],
)
def test_serial_timing_must_fit_the_loop_period(tmp_path: Path, driver: str, loop: str,
                                                message: str) -> None:
    text = f"loop: {loop}\nplant: {{thermal: {{internal_step_s: 0.015625}}}}\ndriver: {driver}\n"
    assert _error(tmp_path, text) == f"{tmp_path / 'rig.yaml'}: {message}"


def test_serial_defaults_fit_the_8_hz_loop(repo: Path) -> None:
    loaded = load_config(repo / "config" / "rig-serial.yaml")
    options = loaded.rig.driver.options
    assert loaded.rig.driver.type == "serial" and not loaded.rig.driver.simulated
    assert isinstance(options, SerialDriverConfig)
    assert options.watchdog_s == 0.5 and options.max_missed_ticks == 3
