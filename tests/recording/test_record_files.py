"""A run record's files are read only as regular files in the run directory: a symlink is
refused (never followed), a corrupt or empty samples.csv is one ConfigError naming it."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from vo2rig.config.schema import ConfigError
from vo2rig.recording import list_runs, load_run, mark_interrupted
from vo2rig.recording.files import LINK_REFUSED, read_record_bytes

SAMPLES = "t_s,reference\n0.0,1.0\n0.125,2.0\n"
SECRET = '{"outcome": "SECRETMETA"}'


def _record(runs: Path, name: str = "20260101T000000-step-pid") -> Path:
    d = runs / name
    d.mkdir(parents=True)
    (d / "samples.csv").write_text(SAMPLES)
    (d / "meta.json").write_text(json.dumps({"run_id": name, "outcome": "completed"}))
    return d


def _link(d: Path, name: str, tmp_path: Path) -> Path:
    """Replace the record's `name` by a symlink to a readable file outside the record."""
    target = tmp_path / f"secret-{name}"
    target.write_text(SECRET if name.endswith(".json") else SAMPLES.replace("1.0", "666"))
    (d / name).unlink(missing_ok=True)
    (d / name).symlink_to(target)
    return target


def test_the_helper_reads_a_file_and_refuses_links_fifos_and_directories(
        tmp_path: Path) -> None:
    (tmp_path / "f").write_bytes(b"abc")
    assert read_record_bytes(tmp_path / "f") == b"abc"
    assert read_record_bytes(tmp_path / "missing") is None
    (tmp_path / "link").symlink_to(tmp_path / "f")
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere")
    os.mkfifo(tmp_path / "fifo")
    (tmp_path / "dir").mkdir()
    for name, reason in [("link", LINK_REFUSED), ("dangling", LINK_REFUSED),
                         ("fifo", "not a regular file"), ("dir", "not a regular file")]:
        with pytest.raises(ConfigError) as e:
            read_record_bytes(tmp_path / name)
        assert str(e.value) == f"{tmp_path / name}: {reason}"


@pytest.mark.parametrize("name", ["samples.csv", "meta.json", "metrics.json"])
def test_load_run_refuses_a_symlinked_file_naming_it(tmp_path: Path, name: str) -> None:
    d = _record(tmp_path / "runs")
    _link(d, name, tmp_path)
    with pytest.raises(ConfigError, match="a symlink") as e:
        load_run(d)
    assert e.value.source == str(d / name)
    assert "SECRETMETA" not in str(e.value) and "666" not in str(e.value)


@pytest.mark.parametrize(("content", "reason"), [
    (bytes(range(128, 256)) + bytes(range(72)), "corrupt: not UTF-8 text (byte 0)"),
    (b"", "corrupt: empty, no header line"),
    (b"\n\n", "corrupt: empty, no header line"),
    (b"hello,world\n1,2\n", "line 1: corrupt: not a samples header (no t_s column)"),
    (b"t_s,reference\n0.0,x\n0.1,2\n", "line 2: corrupt: a field is not a number"),
    (b"t_s,reference\n0.0,1\n0.1\n0.2,2\n", "line 3: expected 2 fields, got 1"),
])
def test_a_corrupt_or_empty_samples_csv_is_one_error(tmp_path: Path, content: bytes,
                                                      reason: str) -> None:
    d = _record(tmp_path / "runs")
    (d / "samples.csv").write_bytes(content)
    with pytest.raises(ConfigError) as e:
        load_run(d)
    assert str(e.value).startswith(f"{d / 'samples.csv'}: {reason}")


def test_a_header_only_record_is_read_with_no_rows(tmp_path: Path) -> None:
    d = _record(tmp_path / "runs")
    (d / "samples.csv").write_text("t_s,reference\n")
    run = load_run(d)
    assert len(run) == 0 and list(run.samples) == ["t_s", "reference"]


def test_the_catalogue_lists_a_symlinked_meta_json_as_unreadable(tmp_path: Path) -> None:
    runs = tmp_path / "runs"
    d = _record(runs)
    _link(d, "meta.json", tmp_path)
    _record(runs, "20260102T000000-step-pid")
    listed = {r["run_id"]: r for r in list_runs(runs)}
    bad = listed[d.name]
    assert bad["outcome"] == "unreadable" and "SECRETMETA" not in json.dumps(bad)
    assert bad["unreadable"] == f"{d / 'meta.json'}: {LINK_REFUSED}"
    assert listed["20260102T000000-step-pid"]["outcome"] == "completed"
    assert mark_interrupted(runs) == []  # the link is left for people to look at
    assert (d / "meta.json").is_symlink()


def test_vo2rig_runs_lists_a_linked_record_as_unreadable(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from vo2rig.cli.main import main

    runs = tmp_path / "runs"
    d = _record(runs)
    _link(d, "meta.json", tmp_path)
    assert main(["runs", "--runs-dir", str(runs)]) == 0
    out = capsys.readouterr().out
    assert d.name in out and "unreadable" in out and "SECRETMETA" not in out
