"""The nidaqmx driver against a fake `nidaqmx` module (no NI hardware or runtime here).

The fake records each task's configuration and every value written; these tests show the
task configuration the example config (config/rig-nidaqmx.yaml) makes, 0 V on the analog
output (and the enable line low) on every exit path, the conversions, and the conformance
suite. The example config passes check-config without the package installed.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import pytest

from vo2rig.cli.main import main
from vo2rig.clock import VirtualClock, WallClock
from vo2rig.config.rig import RigConfig, load_config
from vo2rig.config.schema import ConfigError, build
from vo2rig.drivers import conformance
from vo2rig.drivers.base import FLAG_ADC_OVERRANGE, FLAG_CURRENT_LIMITED, DriverError
from vo2rig.drivers.daqmx import MISSING_PACKAGE, NidaqmxDriver, NidaqmxOptions
from vo2rig.experiments.bench import make_driver
from vo2rig.sensing.channels import rtd_resistance

from _drivers_fake_nidaqmx import FakeDaq, install

REPO = Path(__file__).resolve().parents[2]
EXAMPLE = REPO / "config" / "rig-nidaqmx.yaml"


@pytest.fixture
def daq(monkeypatch: pytest.MonkeyPatch) -> FakeDaq:
    return install(monkeypatch)


@pytest.fixture
def rig() -> RigConfig:
    return load_config(EXAMPLE).rig


def driver_for(rig: RigConfig, **options: object) -> NidaqmxDriver:
    opts = replace(rig.driver.options, **options)
    return NidaqmxDriver(options=opts, channels=rig.channels, clock=WallClock())


def test_the_example_passes_check_config_without_nidaqmx(capsys: pytest.CaptureFixture[str],
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "nidaqmx", None)  # `import nidaqmx` fails, as uninstalled
    assert main(["check-config", "--config", str(EXAMPLE)]) == 0
    assert capsys.readouterr().out == (f"{EXAMPLE}: ok (rig nidaqmx-rig, driver nidaqmx, "
                                       f"hardware)\n")


def test_opening_without_the_package_says_how_to_install_it(
        rig: RigConfig, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "nidaqmx", None)
    drv = make_driver(rig, WallClock())
    with pytest.raises(DriverError, match=r"^" + MISSING_PACKAGE.replace("(", r"\(")
                       .replace(")", r"\)").replace("[", r"\[").replace("]", r"\]")):
        drv.open()
    drv.safe()
    drv.close()  # nothing was opened: nothing to release, no error


def test_the_example_config_makes_these_tasks(daq: FakeDaq, rig: RigConfig) -> None:
    drv = make_driver(rig, WallClock())
    drv.open()
    r0 = rig.channels.rtd.r0_ohm
    assert [t.name for t in daq.tasks] == ["vo2rig-ao", "vo2rig-do", "vo2rig-ai"]
    assert daq.task("vo2rig-ao").configuration() == [
        ("add_ao_voltage_chan", "Dev1/ao0",
         {"name_to_assign_to_channel": "peltier", "min_val": -5.0, "max_val": 5.0})]
    assert daq.task("vo2rig-do").configuration() == [
        ("add_do_chan", "Dev1/port0/line0",
         {"name_to_assign_to_channel": "enable", "line_grouping": "CHAN_PER_LINE"})]
    assert daq.task("vo2rig-ai").configuration() == [
        ("add_ai_voltage_chan", "Dev1/ai0", {"name_to_assign_to_channel": "film",
                                             "terminal_config": "DIFF", "min_val": -5.0,
                                             "max_val": 5.0}),
        ("add_ai_voltage_chan", "Dev1/ai1", {"name_to_assign_to_channel": "psd",
                                             "terminal_config": "DIFF", "min_val": -10.0,
                                             "max_val": 10.0}),
        ("add_ai_rtd_chan", "Dev1/ai2", {"name_to_assign_to_channel": "rtd", "min_val": -20.0,
                                         "max_val": 150.0, "units": "DEG_C",
                                         "rtd_type": "CUSTOM", "resistance_config": "FOUR_WIRE",
                                         "current_excit_source": "INTERNAL",
                                         "current_excit_val": 0.001, "r_0": r0}),
        ("add_ai_voltage_chan", "Dev1/ai3", {"name_to_assign_to_channel": "current",
                                             "terminal_config": "DIFF", "min_val": -5.0,
                                             "max_val": 5.0}),
        ("cfg_samp_clk_timing", "", {"rate": 8.0, "sample_mode": "HW_TIMED_SINGLE_POINT"}),
    ]
    rtd = daq.task("vo2rig-ai").ai_channels["rtd"]
    assert (rtd.ai_rtd_a, rtd.ai_rtd_b, rtd.ai_rtd_c) == (rig.channels.rtd.a,
                                                          rig.channels.rtd.b,
                                                          rig.channels.rtd.c)
    assert daq.task("vo2rig-ai").started
    # 0 V is the first output, and the source stays disabled until a current is commanded
    assert daq.ao_volts == [0.0] and daq.task("vo2rig-do").written == [False]
    drv.close()


def test_currents_become_modulation_volts_clamped_and_flagged(daq: FakeDaq,
                                                              rig: RigConfig) -> None:
    drv = make_driver(rig, WallClock())
    drv.open()
    drv.write(-0.5)
    assert daq.ao_volts[-1] == pytest.approx(-2.5)
    assert daq.task("vo2rig-do").written[-1] is True  # enabled with the first current
    s = drv.read()
    assert s.current_A == -0.5 and not s.flags & FLAG_CURRENT_LIMITED
    drv.write(-3.0)  # beyond current_limit_A = 1: clamped to -1 A = -5 V, flagged
    assert daq.ao_volts[-1] == pytest.approx(-5.0)
    s = drv.read()
    assert s.current_A == -1.0 and s.flags & FLAG_CURRENT_LIMITED
    assert drv.health().counters["clamped_writes"] == 1
    narrow = driver_for(rig, ao_min_V=-2.0)  # the AO range bites before the current limit
    assert narrow.volts_for(-0.6) == pytest.approx((-2.0, -0.4, True))
    assert driver_for(rig, modulation_offset_V=0.05).volts_for(0.0) == (0.05, 0.0, False)
    drv.close()


def test_samples_convert_the_rtd_either_way(daq: FakeDaq, rig: RigConfig) -> None:
    daq.samples.extend([(1.2, -3.0, 40.0)])
    drv = make_driver(rig, WallClock())
    drv.open()
    s = drv.read()
    assert (s.film_V, s.psd_V) == (1.2, -3.0)
    assert s.rtd_ohm == pytest.approx(rtd_resistance(rig.channels.rtd, 40.0))
    assert s.rtd_ohm == pytest.approx(115.54, abs=0.01)  # Pt100 at 40 C, IEC 60751
    drv.close()
    # a sense resistor of 1 kohm in series with the Pt100 from 2.5 V; 4 samples averaged
    sense = driver_for(rig, rtd_mode="sense_resistor", timing="software",
                       averaging_samples=4)
    v = 2.5 * 1000.0 / (1000.0 + 110.0)
    daq.samples.extend([(1.0, 0.0, v - 0.001), (1.2, 0.0, v + 0.001)] * 2)
    sense.open()
    s = sense.read()
    assert s.film_V == pytest.approx(1.1) and s.rtd_ohm == pytest.approx(110.0, rel=1e-5)
    ai = daq.tasks[-1]
    assert ai.configuration()[2] == ("add_ai_voltage_chan", "Dev1/ai2", {
        "name_to_assign_to_channel": "rtd", "terminal_config": "DIFF", "min_val": -5.0,
        "max_val": 5.0})
    assert not any(c[0] == "cfg_samp_clk_timing" for c in ai.configuration())
    daq.samples.append((6.0, 0.0, v))  # beyond the film's +-5 V range
    daq.samples.extend([(6.0, 0.0, v)] * 3)
    assert sense.read().flags & FLAG_ADC_OVERRANGE
    sense.close()


def test_health_says_how_the_reads_are_timed(daq: FakeDaq, rig: RigConfig) -> None:
    drv = make_driver(rig, WallClock())
    drv.open()
    daq.late = True
    drv.read()
    h = drv.health()
    assert h.counters["hardware_timed"] == 1 and h.counters["late_sample_clocks"] == 1
    assert "hardware-timed on the DAQ's sample clock" in h.detail
    drv.close()
    soft = driver_for(rig, timing="software")
    soft.open()
    assert soft.health().counters["hardware_timed"] == 0
    assert "software-timed" in soft.health().detail
    soft.close()


# -- 0 V on every exit path ------------------------------------------------------------------

def _driving(daq: FakeDaq, rig: RigConfig) -> NidaqmxDriver:
    drv = driver_for(rig)
    drv.open()
    drv.write(-0.8)
    assert daq.ao_volts[-1] == pytest.approx(-4.0)
    return drv


def _assert_off(daq: FakeDaq) -> None:
    assert daq.ao_volts[-1] == 0.0
    assert daq.task("vo2rig-do").written[-1] is False


def test_safe_puts_0_V_and_clears_the_enable_line(daq: FakeDaq, rig: RigConfig) -> None:
    drv = _driving(daq, rig)
    drv.safe()
    _assert_off(daq)
    drv.close()


def test_close_puts_0_V_releases_every_task_and_is_idempotent(daq: FakeDaq,
                                                             rig: RigConfig) -> None:
    drv = _driving(daq, rig)
    drv.close()
    _assert_off(daq)
    assert all(t.closed for t in daq.tasks)
    drv.close()
    drv.safe()


@pytest.mark.parametrize("failing", ["start", "add_ai_rtd_chan", "cfg_samp_clk_timing"])
def test_a_failed_open_leaves_0_V_and_no_task_open(daq: FakeDaq, rig: RigConfig,
                                                   failing: str) -> None:
    daq.fail.add(failing)
    drv = driver_for(rig)
    with pytest.raises(DriverError, match=f"nidaqmx driver: cannot open Dev1: DaqError: fake "
                       f"DAQmx error in {failing}"):
        drv.open()
    _assert_off(daq)
    assert all(t.closed for t in daq.tasks)


def test_a_failed_read_is_a_driver_error_and_the_loop_safe_gives_0_V(daq: FakeDaq,
                                                                     rig: RigConfig) -> None:
    drv = _driving(daq, rig)
    daq.fail.add("ai.read")
    with pytest.raises(DriverError, match="nidaqmx driver: read failed: DaqError"):
        drv.read()
    drv.safe()  # what the control cycle does on a driver fault
    _assert_off(daq)
    assert drv.health().counters["errors"] == 1
    drv.close()


def test_a_failed_enable_write_drops_the_output_to_0_V(daq: FakeDaq, rig: RigConfig) -> None:
    drv = driver_for(rig)
    drv.open()
    daq.fail.add("do.write")
    with pytest.raises(DriverError, match="nidaqmx driver: write failed"):
        drv.write(-0.5)
    assert daq.ao_volts[-1] == 0.0  # the driver's own safe() after the failure
    assert drv.read().current_A == 0.0
    drv.close()
    assert daq.ao_volts[-1] == 0.0 and all(t.closed for t in daq.tasks)


def test_a_failed_analog_write_is_a_driver_error_and_safe_never_raises(daq: FakeDaq,
                                                                       rig: RigConfig) -> None:
    drv = _driving(daq, rig)
    daq.fail.add("ao.write")
    with pytest.raises(DriverError, match="nidaqmx driver: write failed"):
        drv.write(-0.2)
    assert daq.task("vo2rig-do").written[-1] is False  # the source disabled instead
    drv.safe()
    drv.close()
    assert all(t.closed for t in daq.tasks)


# -- config checks ---------------------------------------------------------------------------

@pytest.mark.parametrize(("change", "message"), [
    ({"loop": {"period_s": 0.125}},
     "driver.options.timing: hardware paces the loop on the DAQ's sample clock: expected "
     "loop.scheduler.pacing: driver, got 'clock'"),
    ({"driver.options.timing": "software"},
     "driver.options.timing: software reads on demand and does not wait: expected "
     "loop.scheduler.pacing: clock, got 'driver'"),
    ({"driver.options.period_s": 0.1},
     "driver.options.period_s: expected equal to loop.period_s = 0.125 (the sample clock is "
     "the loop's), got 0.1"),
    ({"driver.options.averaging_samples": 4},
     "driver.options.averaging_samples: expected 1 with timing: hardware (one sample per "
     "tick of the sample clock), got 4"),
    ({"driver.options.ao_min_V": 0.5},
     "driver.options.ao_min_V: expected ao_min_V <= 0 <= ao_max_V (0 V is the safe output), "
     "got 0.5 .. 5"),
    ({"driver.options.terminal_config": "single"},
     "driver.options.terminal_config: expected one of 'rse', 'nrse', 'differential', "
     "'pseudo-differential', got 'single'"),
    ({"driver.options.modulation_V_per_A": -5.0},
     "driver.options.modulation_V_per_A: expected a number > 0 and <= 1000, got -5.0"),
    ({"driver.options.current_limit_A": 0.5},
     "safety.current_limit_A: expected at most driver.options.current_limit_A = 0.5 (what "
     "the driver can source), got 1"),
    ({"driver.options.volts_per_A": 5.0}, "driver.options.volts_per_A: unknown key"),
    ({"driver.options.current_channel": None},
     "safety.actuator_check: driver 'nidaqmx' (with these options) cannot measure the Peltier "
     "current, so the loop cannot see whether the current it commands flows: give the driver "
     "a current input if it has one, or set safety.actuator_check: off"),
])
def test_wrong_options_are_named(change: dict[str, object], message: str) -> None:
    import yaml

    data = yaml.safe_load(EXAMPLE.read_text())
    for key, value in change.items():
        node = data
        *parents, last = key.split(".")
        for k in parents:
            node = node[k]
        node[last] = value
    with pytest.raises(ConfigError) as err:
        build(RigConfig, data, "rig-nidaqmx.yaml")
    assert str(err.value).startswith(f"rig-nidaqmx.yaml: {message}"), str(err.value)


def test_without_a_current_input_it_reports_nan_and_runs_with_the_check_off_and_a_warning(
        daq: FakeDaq, tmp_path: Path) -> None:
    import yaml

    from vo2rig.config.rig import LoadedConfig
    from vo2rig.experiments.bench import Bench

    data = yaml.safe_load(EXAMPLE.read_text())
    del data["driver"]["options"]["current_channel"]
    data.setdefault("safety", {})["actuator_check"] = "off"
    rig = build(RigConfig, data, "rig-nidaqmx.yaml")
    assert not rig.driver.measures_current and NidaqmxDriver.measures_current is False
    events: list[tuple[str, dict[str, object]]] = []
    bench = Bench(LoadedConfig(rig, tmp_path / "rig.yaml", ""), WallClock(),
                  runs_dir=str(tmp_path / "runs"), log=lambda e, **kw: events.append((e, kw)))
    assert [e for e, _ in events] == ["actuator_check_off"]
    assert "not compared with the command" in str(events[0][1]["warning"])
    assert bench.cycle.safety.actuator is None
    bench.open()
    try:
        assert math.isnan(bench.driver.read().current_meas_A)
        assert len(daq.task("vo2rig-ai").ai_channels.props) == 3
    finally:
        bench.close()


def test_the_nidaqmx_driver_is_hardware_refused_on_the_virtual_clock(rig: RigConfig) -> None:
    assert rig.driver.simulated is False and NidaqmxOptions().timing == "software"
    with pytest.raises(ConfigError, match="driver 'nidaqmx' is a hardware driver"):
        make_driver(rig, VirtualClock())


# -- the conformance suite -------------------------------------------------------------------

@pytest.mark.parametrize("check", conformance.CHECKS, ids=conformance.check_id)
@pytest.mark.parametrize("timing", ["hardware", "software"])
def test_nidaqmx_conforms(check: Callable[[conformance.Harness], None], timing: str,
                          daq: FakeDaq, rig: RigConfig) -> None:
    opts = replace(rig.driver.options, timing=timing)

    def volts_as_current(_: object) -> float:
        return daq.ao_volts[-1] / opts.modulation_V_per_A if daq.tasks else 0.0

    check(conformance.Harness(
        make=lambda: NidaqmxDriver(options=opts, channels=rig.channels, clock=WallClock()),
        period_s=rig.loop.period_s, output_A=volts_as_current,
        break_link=lambda d: daq.fail.add("ai.read"),
        stop_output=lambda d: setattr(daq, "output_off", True),
        restore_output=lambda d: setattr(daq, "output_off", False)))
    assert not math.isnan(volts_as_current(None))
