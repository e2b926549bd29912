"""`vo2rig --version`: the package's version and the versions of the files it reads and writes.

Each file format's version is the constant its reader and writer use (CHANGELOG.md has an
entry per version; tests/packaging/test_version.py holds the two together).
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from vo2rig.version import __version__


def format_versions() -> dict[str, str]:
    """File format -> its current version, from the modules that read and write it."""
    # imported here, not at the top: `--version` is the only user and the rest of the
    # command line starts without them
    from vo2rig.bridge.protocol import PROTO_MAJOR, PROTO_MINOR
    from vo2rig.campaign.summary import RESULTS_FORMAT_VERSION
    from vo2rig.control.store import CASCADE_FORMAT, FORMAT
    from vo2rig.recording.writer import RECORD_FORMAT
    from vo2rig.sensing import model_file, psd_calibration

    return {
        "run records (record_format)": str(RECORD_FORMAT),
        "self-sensing model files": str(model_file.FORMAT_VERSION),
        "PSD calibration files": str(psd_calibration.FORMAT_VERSION),
        "controller files": f"{FORMAT}, {CASCADE_FORMAT} (cascade)",
        "serial wire protocol": f"{PROTO_MAJOR}.{PROTO_MINOR}",
        "campaign results": str(RESULTS_FORMAT_VERSION),
    }


def version_text() -> str:
    lines = [f"vo2rig {__version__}", "file formats (CHANGELOG.md):"]
    lines += [f"  {name:30s} {v}" for name, v in format_versions().items()]
    return "\n".join(lines)


class VersionAction(argparse.Action):
    def __init__(self, option_strings: list[str], dest: str = argparse.SUPPRESS,
                 **kwargs: Any) -> None:
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS,
                         help="print vo2rig's version and its file formats' versions, exit 0")

    def __call__(self, parser: argparse.ArgumentParser, *args: Any) -> None:
        print(version_text())
        sys.stdout.flush()
        parser.exit(0)
