"""`vo2rig --version` prints the package's version and each file format's current version,
and each of those is the one CHANGELOG.md marks current (a bump without its entry fails)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from vo2rig.cli.main import main
from vo2rig.cli.version import format_versions
from vo2rig.version import __version__

CHANGELOG = Path(__file__).resolve().parents[2] / "CHANGELOG.md"
# format name in --version -> (CHANGELOG section heading prefix, how its current entry reads)
SECTIONS = {
    "run records (record_format)": ("## Run records", r"\*\*record_format {v}\*\* \(current\)"),
    "self-sensing model files": ("## Self-sensing model files",
                                 r"\*\*format_version {v}\*\* \(current"),
    "PSD calibration files": ("## PSD calibration files", r"\*\*format_version {v}\*\* \(current"),
    "controller files": ("## Controller files", r"\*\*{v2}\*\* \(current"),
    "serial wire protocol": ("## Serial wire protocol", r"\*\*{v}\*\* \(current\)"),
    "campaign results": ("## Campaign results", r"\*\*{v}\*\* \(current\)"),
}


def _section(heading: str) -> str:
    text = CHANGELOG.read_text()
    start = text.index(heading)
    end = text.find("\n## ", start + 1)
    return text[start:end if end > 0 else len(text)]


def test_version_prints_the_package_and_format_versions(capsys: pytest.CaptureFixture[str]
                                                        ) -> None:
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    assert out.splitlines()[0] == f"vo2rig {__version__}"
    for name, version in format_versions().items():
        assert f"{name}" in out and version in out


@pytest.mark.parametrize("name", sorted(SECTIONS))
def test_each_format_version_is_the_changelogs_current_one(name: str) -> None:
    heading, pattern = SECTIONS[name]
    version = format_versions()[name]
    v2 = re.escape(version.split(", ")[-1].split(" ")[0])
    regex = pattern.format(v=re.escape(version), v2=v2)
    assert re.search(regex, _section(heading)), f"CHANGELOG.md {heading}: no {regex}"
    assert set(SECTIONS) == set(format_versions())
