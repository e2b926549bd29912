"""The `waveform` kind: the expression parser, the CSV reader, interpolation, bounds."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from vo2rig.config.schema import ConfigError
from vo2rig.experiments import definitions as defs
from vo2rig.experiments.expression import ExpressionError, compile_expression
from vo2rig.experiments.waveform import WaveformProgram, read_waveform_csv

REPO = Path(__file__).resolve().parents[2]
LIMITS = defs.RigLimits(deflection_um=(0.0, 70.0), temperature_C=(5.0, 95.0))


def test_expression_follows_python_arithmetic() -> None:
    f = compile_expression("35 + 10 * sin(2 * pi * 0.01 * t) - 2**2 + max(0, min(t, 3))")
    for t in (0.0, 12.5, 250.0):
        want = 35 + 10 * math.sin(2 * math.pi * 0.01 * t) - 4 + max(0, min(t, 3))
        assert f(t) == pytest.approx(want)
    assert compile_expression("-2**2")(0) == -4.0  # as in Python
    assert compile_expression("2**-1")(0) == 0.5
    assert compile_expression("2**3**2")(0) == 512.0  # right-associative
    assert compile_expression("1e-3 * t + e")(1000.0) == pytest.approx(1 + math.e)


@pytest.mark.parametrize(("text", "column", "what"), [
    ("t^2", 2, "use \\*\\*"),
    ("35 + x", 6, "unknown name 'x'"),
    ("1 +", 4, "expected a number"),
    ("sin(1, 2)", 1, "one argument"),
    ("max(1)", 1, "two or more"),
    ("(1 + t", 7, "expected '\\)'"),
    ("__import__('os')", 12, "unexpected character"),
    ("t.real", 2, "unexpected"),
    ("1 2", 3, "unexpected '2'"),
    ("(" * 50 + "1" + ")" * 50, 41, "nested deeper"),
    ("", 1, "empty"),
])
def test_a_bad_expression_names_its_column(text: str, column: int, what: str) -> None:
    with pytest.raises(ExpressionError, match=f"column {column}: .*{what}") as exc:
        compile_expression(text)
    assert exc.value.column == column



@given(st.lists(st.integers(-50, 50), min_size=1, max_size=6),
       st.lists(st.sampled_from(["+", "-", "*"]), min_size=5, max_size=5))
def test_integer_arithmetic_matches_python(nums: list[int], ops: list[str]) -> None:
    text = str(nums[0]) + "".join(f" {op} ({n})" for op, n in zip(ops, nums[1:], strict=False))
    tree = compile(text, "<test>", "eval")  # the reference result only: the parser never evals
    assert compile_expression(text)(0.0) == float(eval(tree, {"__builtins__": {}}))



@given(st.text(max_size=40))
def test_any_text_compiles_or_is_an_expression_error(text: str) -> None:
    try:
        compile_expression(text)
    except ExpressionError as exc:
        assert 1 <= exc.column <= len(text) + 1


def test_csv_rows_interpolated_at_the_tick(tmp_path: Path) -> None:
    path = tmp_path / "w.csv"
    path.write_text("# a comment\ntime_s,deflection_um\n0,10\n2,20\n\n4,20  # hold\n")
    times, values = read_waveform_csv(path, "w.csv")
    assert times == (0.0, 2.0, 4.0) and values == (10.0, 20.0, 20.0)
    prog = WaveformProgram(4.0, "deflection", times, values, initial_s=1.0)
    assert prog.duration_s == 5.0 and prog.scored_from_s == 1.0
    assert [prog.reference(t) for t in (0.0, 1.0, 1.5, 2.0, 3.0, 4.0, 9.0)] == [
        10.0, 10.0, 12.5, 15.0, 20.0, 20.0, 20.0]


@pytest.mark.parametrize(("body", "where"), [
    ("0,10\n1,abc\n", "line 2, column 2: expected a number, got 'abc'"),
    ("0,10\n1\n", "line 2: expected 2 columns"),
    ("0,10\n0,20\n", "line 2, column 1: expected times increasing"),
    ("-1,10\n", "line 1, column 1: expected a time >= 0"),
    ("time,value\n", "no \\(time_s, value\\) rows"),
    ("0,nan\n", "line 1, column 2: expected a number"),
])
def test_a_bad_csv_names_file_line_and_column(tmp_path: Path, body: str, where: str) -> None:
    path = tmp_path / "w.csv"
    path.write_text(body)
    with pytest.raises(ConfigError, match=f"^shown.csv: {where}"):
        read_waveform_csv(path, "shown.csv")


def _experiment(tmp_path: Path, params: str) -> Path:
    d = tmp_path / "experiments"
    (d / "w").mkdir(parents=True, exist_ok=True)
    (d / "w" / "ramp.csv").write_text("0,20\n10,60\n")
    (d / "wf.yaml").write_text(f"kind: waveform\ncontrollers: [pid]\ndefault_controller: pid\n"
                               f"params: {params}\n")
    return d


def test_load_checks_every_reference_against_the_rig(tmp_path: Path) -> None:
    d = _experiment(tmp_path, "{csv: w/ramp.csv, initial_s: 5}")
    exp = defs.load_experiment(d, "wf", None, LIMITS)
    assert exp.params.times == (0.0, 10.0) and exp.params.length_s == 10.0
    assert "times" not in exp.plain_params()  # the rows are not parameters in meta.json
    with pytest.raises(ConfigError, match=r"params.csv: w/ramp.csv: row 2 \(t = 10 s\): "
                                          r"expected a value within .* 0 .. 50 um, got 60"):
        defs.load_experiment(d, "wf", None, defs.RigLimits(deflection_um=(0.0, 50.0)))
    with pytest.raises(ConfigError, match=r"params.expression: at t = 4.125 s: expected a "
                                          r"value within .* got 70.25"):
        defs.load_experiment(d, "wf", {"csv": "", "expression": "62 + 2 * t",
                                       "duration_s": 10}, LIMITS)
    with pytest.raises(ConfigError, match="cannot be evaluated: math domain error"):
        defs.load_experiment(d, "wf", {"csv": "", "expression": "30 + log(t - 1)",
                                       "duration_s": 10}, LIMITS)
    temp = defs.load_experiment(d, "wf", {"mode": "temperature", "csv": "",
                                          "expression": "30 + t", "duration_s": 10}, LIMITS)
    assert temp.params.mode == "temperature"


@pytest.mark.parametrize("csv", ["../rig.yaml", "/etc/passwd.csv", "w/../../x.csv", "x.txt",
                                 ".hidden.csv"])
def test_csv_stays_inside_the_experiments_directory(tmp_path: Path, csv: str) -> None:
    d = _experiment(tmp_path, "{csv: w/ramp.csv}")
    with pytest.raises(ConfigError, match="params.csv: expected a relative path"):
        defs.load_experiment(d, "wf", {"csv": csv}, LIMITS)


def test_a_symlink_out_of_the_experiments_directory_is_refused(tmp_path: Path) -> None:
    d = _experiment(tmp_path, "{csv: w/ramp.csv}")
    (tmp_path / "outside.csv").write_text("0,20\n")
    (d / "w" / "link.csv").symlink_to(tmp_path / "outside.csv")
    with pytest.raises(ConfigError, match="expected a file inside the experiments directory"):
        defs.load_experiment(d, "wf", {"csv": "w/link.csv"}, LIMITS)


def test_exactly_one_source_and_a_length(tmp_path: Path) -> None:
    d = _experiment(tmp_path, "{csv: w/ramp.csv}")
    with pytest.raises(ConfigError, match="exactly one of expression and csv"):
        defs.load_experiment(d, "wf", {"expression": "30"}, LIMITS)
    with pytest.raises(ConfigError, match="duration_s: expected a length > 0"):
        defs.load_experiment(d, "wf", {"csv": "", "expression": "30"}, LIMITS)


@pytest.mark.slow
def test_simulate_runs_the_shipped_waveforms(tmp_path: Path) -> None:
    from vo2rig.config.rig import load_config
    from vo2rig.experiments.simulate import simulate

    loaded = load_config(str(REPO / "config" / "rig.yaml"))
    res = simulate(loaded, "waveform-csv", "pid", seed=2, runs_dir=str(tmp_path),
                   overrides={"initial_s": 30.0})
    assert res.prepared.run.outcome == "completed"
    m = res.prepared.metrics
    assert m is not None and 0 < m["rmse_um"] < 10 and m["scored_from_s"] == 30.0
    temp = simulate(loaded, "waveform-temperature", seed=2, runs_dir=str(tmp_path),
                    overrides={"duration_s": 60.0})
    tm = temp.prepared.metrics
    assert temp.prepared.run.outcome == "completed" and tm is not None
    assert 0 < tm["rmse_C"] < 5 and "rmse_um" not in tm


def test_a_temperature_waveform_is_checked_against_the_safety_band(tmp_path: Path) -> None:
    d = _experiment(tmp_path, "{csv: w/ramp.csv, mode: temperature}")
    assert defs.load_experiment(d, "wf", None, LIMITS).params.values == (20.0, 60.0)
    with pytest.raises(ConfigError, match=r"safety.temperature_min_C .. temperature_max_C = "
                                          r"15 .. 50 C, got 60"):
        defs.load_experiment(d, "wf", None, defs.RigLimits(temperature_C=(15.0, 50.0)))
