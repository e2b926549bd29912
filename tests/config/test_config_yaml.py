"""The YAML reader: YAML 1.2 numbers, duplicate keys, empty files, and bounded input.

Every hostile or malformed file gives one ConfigError naming the file (and the
key or line), never a traceback, a hang or unbounded memory; `check-config`
turns it into one line on stderr and exit code 2.
"""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vo2rig.cli.main import main
from vo2rig.config.files import (
    MAX_DEPTH,
    MAX_FILE_BYTES,
    MAX_NODES,
    MAX_VALUE_CHARS,
    parse_yaml_text,
    parse_yaml_value,
    read_yaml,
)
from vo2rig.config.schema import ConfigError

from _hypothesis_budget import examples

REPO = Path(__file__).resolve().parents[2]


def _write(tmp_path: Path, text: str, name: str = "rig.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def _error(path: Path) -> str:
    with pytest.raises(ConfigError) as exc:
        read_yaml(path)
    return str(exc.value)


def check_config(path: Path | str) -> subprocess.CompletedProcess[str]:
    """`vo2rig check-config --config PATH` in this process: (exit code, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["check-config", "--config", str(path)])
    return subprocess.CompletedProcess([], code, out.getvalue(), err.getvalue())


def check_config_process(path: Path | str) -> subprocess.CompletedProcess[str]:
    """The same in a child process (what a user sees, tracebacks included)."""
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.run([sys.executable, "-m", "vo2rig", "check-config", "--config", str(path)],
                          capture_output=True, text=True, env=env, timeout=60)


# -- YAML 1.2 scalars -------------------------------------------------------------------------

@pytest.mark.parametrize(
    ("text", "value"),
    [
        ("1e6", 1e6), ("1.0e-3", 1e-3), ("-2.5E+2", -250.0), (".5", 0.5), ("5.", 5.0),
        ("+7", 7), ("017", 17), ("0o17", 15), ("0x1f", 31), (".inf", float("inf")),
        ("-.Inf", float("-inf")), ("true", True), ("FALSE", False), ("~", None), ("null", None),
        # YAML 1.1 read these as 750, 1000, a date, booleans; YAML 1.2 reads strings
        ("12:30", "12:30"), ("1_000", "1_000"), ("2024-01-01", "2024-01-01"), ("yes", "yes"),
        ("no", "no"), ("on", "on"), ("off", "off"), ("y", "y"), ("0b101", "0b101"),
        ('"1e6"', "1e6"),
    ],
)
def test_scalars_follow_yaml_1_2_core(tmp_path: Path, text: str, value: object) -> None:
    data, _ = read_yaml(_write(tmp_path, f"a: {text}\n"))
    assert data == {"a": value}
    assert type(data["a"]) is type(value)


def test_yes_for_a_boolean_key_is_an_error_naming_the_key(tmp_path: Path) -> None:
    p = _write(tmp_path, "loop:\n  scheduler:\n    lock_memory: yes\n")
    proc = check_config(p)
    assert proc.returncode == 2
    assert proc.stderr.strip() == (f"vo2rig: {p}: loop.scheduler.lock_memory: expected true or "
                                   "false, got 'yes'")


def test_exponent_numbers_are_accepted_by_the_schema(tmp_path: Path) -> None:
    p = _write(tmp_path, "safety:\n  film_open_ohm: 2e6\n  film_short_ohm: 1e2\n")
    proc = check_config(p)
    assert proc.returncode == 0, proc.stderr


def test_sexagesimal_is_not_a_number(tmp_path: Path) -> None:
    p = _write(tmp_path, "safety:\n  stuck_s: 1:30\n")
    proc = check_config(p)
    assert proc.returncode == 2
    assert proc.stderr.strip().startswith(f"vo2rig: {p}: safety.stuck_s: expected a number")
    assert proc.stderr.strip().endswith("got '1:30'")


# -- duplicate keys and empty files ----------------------------------------------------------

@pytest.mark.subprocess
def test_duplicate_key_names_both_lines(tmp_path: Path) -> None:
    lines = ["rig_id: sim-rig"] + [f"# filler {i}" for i in range(9)]
    lines += ["safety:", "  current_limit_A: 1.2"]  # line 12
    lines += [f"  # filler {i}" for i in range(27)]
    lines += ["  current_limit_A: 50.0"]  # line 40
    p = _write(tmp_path, "\n".join(lines) + "\n")
    assert lines[11] == "  current_limit_A: 1.2" and lines[39] == "  current_limit_A: 50.0"
    proc = check_config_process(p)
    assert proc.returncode == 2
    assert proc.stderr.strip() == (
        f"vo2rig: {p}: safety.current_limit_A: defined twice, at lines 12 and 40")
    assert "Traceback" not in proc.stderr


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("a: 1\na: 2\n", "a: defined twice, at lines 1 and 2"),
        ("x:\n  - {k: 1, k: 2}\n", "x[0].k: defined twice, at lines 2 and 2"),
        ("x: [{}, {b: {c: 1, c: 1}}]\n", "x[1].b.c: defined twice, at lines 1 and 1"),
        ("1: a\n1: b\n", "1: defined twice, at lines 1 and 2"),
        ("? [1]\n: x\n", "(top level): line 1: a key must be a plain value, not a list or mapping"),
    ],
)
def test_duplicate_and_complex_keys(tmp_path: Path, text: str, message: str) -> None:
    p = _write(tmp_path, text)
    assert _error(p) == f"{p}: {message}"


@pytest.mark.parametrize("text", ["", "\n\n", "# only a comment\n", "  # indented\n# two\n"])
def test_empty_or_comment_only_file_is_an_error(tmp_path: Path, text: str) -> None:
    p = _write(tmp_path, text)
    proc = check_config(p)
    assert proc.returncode == 2
    assert proc.stderr.strip() == (
        f"vo2rig: {p}: empty file: no YAML document (only comments or blanks)")


def test_explicit_null_document_is_not_a_rig(tmp_path: Path) -> None:
    p = _write(tmp_path, "~\n")
    proc = check_config(p)
    assert proc.returncode == 2
    assert proc.stderr.strip() == (
        f"vo2rig: {p}: (top level): expected a mapping, got nothing (null)")


# -- bounded input ---------------------------------------------------------------------------

@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("a: " + "9" * 5000 + "\n", "line 1, column 4: integer of 5000 characters (at most 100)"),
        ("a: -" + "1" * 200 + ".5\n", "line 1, column 4: number of 203 characters (at most 100)"),
        ("a: " + "[" * 5000 + "]" * 5000 + "\n", None),
        ("a: " + "{b: " * 3000 + "1" + "}" * 3000 + "\n", None),
        ("".join("  " * i + f"k{i}:\n" for i in range(200)), None),
        ("a: &a [1, *a]\n", "nested deeper than 32 levels with aliases expanded"),
        ("a: !!python/object:os.system x\n",
         "line 1, column 4: tag !!python/object:os.system is not supported"),
        ("a: !!timestamp 2001-12-14\n", "line 1, column 4: tag !!timestamp is not supported"),
        ("a: !!int 12:30\n", "line 1, column 4: not an integer: '12:30'"),
        ("a: [1, 2\n", None),
        ("---\na: 1\n---\nb: 2\n", None),
        ("a: \x07\n", None),
    ],
)
def test_hostile_text_gives_one_message(tmp_path: Path, text: str, message: str | None) -> None:
    p = _write(tmp_path, text)
    err = _error(p)
    assert err.startswith(f"{p}: ")
    if message is not None:
        assert err == f"{p}: {message}"
    assert "\n" not in err


def test_aliases_share_a_value_but_cannot_expand_without_bound(tmp_path: Path) -> None:
    data, _ = read_yaml(_write(tmp_path, "a: &x [1, 2]\nb: *x\n", "ok.yaml"))
    assert data == {"a": [1, 2], "b": [1, 2]}
    laughs = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    laughs += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]" for i in range(1, 9)]
    err = _error(_write(tmp_path, "\n".join(laughs) + "\n"))  # 10^9 values expanded
    assert err.endswith(f"more than {MAX_NODES} values with aliases expanded")


def test_deep_nesting_is_refused_at_the_depth_bound(tmp_path: Path) -> None:
    ok = "a: " + "[" * (MAX_DEPTH - 1) + "]" * (MAX_DEPTH - 1) + "\n"
    read_yaml(_write(tmp_path, ok, "ok.yaml"))
    deep = "a: " + "[" * MAX_DEPTH + "]" * MAX_DEPTH + "\n"
    assert f"nested deeper than {MAX_DEPTH} levels" in _error(_write(tmp_path, deep))


def test_too_many_values_are_refused(tmp_path: Path) -> None:
    p = _write(tmp_path, "[" + "0," * MAX_NODES + "0]\n")
    assert _error(p).endswith(f"more than {MAX_NODES} values in one file")


@pytest.mark.subprocess
def test_large_file_is_refused_before_reading(tmp_path: Path) -> None:
    p = tmp_path / "big.yaml"
    with p.open("wb") as fh:
        fh.truncate(20 * 1024 * 1024)  # 20 MB, sparse
    assert _error(p) == f"{p}: too large: {20 * 1024 * 1024} bytes (at most {MAX_FILE_BYTES})"
    proc = check_config_process(p)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr


@pytest.mark.parametrize(("path", "kind"), [("/dev/zero", "a device"), ("/dev/null", "a device")])
def test_devices_are_refused(path: str, kind: str) -> None:
    proc = check_config(path)
    assert proc.returncode == 2
    assert proc.stderr.strip() == f"vo2rig: {path}: cannot read: {kind}, not a file"


def test_directory_is_refused(tmp_path: Path) -> None:
    assert _error(tmp_path) == f"{tmp_path}: cannot read: a directory, not a file"


@pytest.mark.subprocess
def test_fifo_is_refused_without_waiting_for_a_writer(tmp_path: Path) -> None:
    fifo = tmp_path / "rig.yaml"
    os.mkfifo(fifo)
    result: list[str] = []
    t = threading.Thread(target=lambda: result.append(_error(fifo)), daemon=True)
    t.start()
    t.join(10)
    assert not t.is_alive(), "reading a FIFO hung"
    assert result == [f"{fifo}: cannot read: a FIFO, not a file"]
    proc = check_config_process(fifo)
    assert proc.returncode == 2 and "FIFO" in proc.stderr


def test_not_utf8_and_missing(tmp_path: Path) -> None:
    p = tmp_path / "rig.yaml"
    p.write_bytes(b"a: \xff\xfe\n")
    assert _error(p) == f"{p}: cannot read: not UTF-8 text (byte 3)"
    assert _error(tmp_path / "none.yaml") == f"{tmp_path / 'none.yaml'}: file not found"


def test_override_values_are_bounded() -> None:
    with pytest.raises(ConfigError) as exc:
        parse_yaml_value("9" * 5000, "--set", "hold_s")
    assert str(exc.value) == (
        "--set: hold_s: line 1, column 1: integer of 5000 characters (at most 100)")
    with pytest.raises(ConfigError) as exc:
        parse_yaml_value("[" + "1," * MAX_VALUE_CHARS + "1]", "--set", "setpoints_um")
    assert str(exc.value).startswith("--set: setpoints_um: value too long")
    assert parse_yaml_value("", "--set", "k") is None
    assert parse_yaml_value("[20, 4e1]", "--set", "k") == [20, 40.0]


def test_the_repository_files_read_as_before() -> None:
    """Every YAML file shipped reads the same under YAML 1.2 as PyYAML's 1.1 did."""
    files = sorted((REPO / "config").rglob("*.yaml"))
    assert len(files) >= 10
    for f in files:
        data, _ = read_yaml(f)
        assert data == yaml.safe_load(f.read_text()), f


# -- fuzz ------------------------------------------------------------------------------------

_YAML_CHARS = st.sampled_from(list("ab01:-[]{},&*!|>'\"#?%@` \n\t.eE+_~") + ["\u00e9", "\x00"])


@settings(max_examples=examples(300), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.text(_YAML_CHARS, max_size=80))
def test_fuzzed_text_parses_or_gives_config_error(text: str) -> None:
    try:
        parse_yaml_text(text, "fuzz.yaml")
    except ConfigError as exc:
        assert str(exc).startswith("fuzz.yaml")
        assert "\n" not in str(exc)


@settings(max_examples=examples(150), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False)
    | st.text(st.characters(codec="utf-8", exclude_categories=("Cs", "Cc")), max_size=12),
    lambda kids: st.lists(kids, max_size=4) | st.dictionaries(
        st.text("abcxyz_", min_size=1, max_size=4), kids, max_size=4),
    max_leaves=20,
))
def test_dumped_data_reads_back_the_same(value: object) -> None:
    """What the writers (yaml.safe_dump) produce reads back unchanged, except 1.1-only strings."""
    text = yaml.safe_dump({"v": value})
    back = parse_yaml_text(text, "dump.yaml")
    expected = yaml.safe_load(text)
    if back != expected:
        # only strings YAML 1.1 leaves plain but 1.2 reads as numbers may differ (e.g. 1e5)
        assert _plain_strings_differ(back, expected), (text, back, expected)


def _plain_strings_differ(a: object, b: object) -> bool:
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(a[k] == b[k] or _plain_strings_differ(a[k], b[k])
                                            for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(x == y or _plain_strings_differ(x, y)
                                        for x, y in zip(a, b, strict=True))
    return isinstance(b, str) and isinstance(a, int | float)
