"""`vo2rig report` on a record it cannot draw: one line naming the file, a non-zero exit,
no traceback (a corrupt, empty or symlinked samples.csv; a record without a drawn column)."""

from __future__ import annotations

from pathlib import Path

import pytest

from vo2rig.cli.main import main


@pytest.mark.parametrize(("content", "reason"), [
    pytest.param(bytes(range(128, 256)) + bytes(range(72)), "corrupt: not UTF-8 text",
                 id="random-bytes"),
    pytest.param(b"", "corrupt: empty, no header line", id="empty"),
    pytest.param(None, "a symlink: the files of a run record are not followed",
                 id="symlink"),
    pytest.param(b"t_s,reference\n", "no column 'deflection_actual_um'", id="header-only",
                 marks=pytest.mark.slow),  # reaches the drawing: imports matplotlib
])
def test_report_of_a_bad_record_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                            content: bytes | None, reason: str) -> None:
    d = tmp_path / "runs" / "20260101T000000-step-pid"
    d.mkdir(parents=True)
    if content is None:
        (tmp_path / "secret.csv").write_text("t_s,reference\n0,666\n")
        (d / "samples.csv").symlink_to(tmp_path / "secret.csv")
    else:
        (d / "samples.csv").write_bytes(content)
    assert main(["report", str(d), "--out", str(tmp_path / "r.png")]) == 2
    err = capsys.readouterr().err
    assert err == f"vo2rig: {d / 'samples.csv'}: {err.split(': ', 2)[2]}"
    assert reason in err and err.count("\n") == 1 and "Traceback" not in err
    assert not (tmp_path / "r.png").exists()
