"""Build the portable C firmware core with gcc and run its host tests on the shared vectors.

The same binary `make -C firmware_bridge test` builds: the core plus
host/test_core.c, with the sanitizers when the toolchain has them.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

from _bridge_helpers import REPO, VECTORS

FW = REPO / "firmware_bridge"
WARN = ["-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-Wshadow",
        "-Wstrict-prototypes", "-Wconversion", "-O1", "-g"]
SAN = ["-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer"]


def _compile(cc: str, out: Path, extra: list[str]) -> subprocess.CompletedProcess[str]:
    sources = sorted(str(s) for s in (*FW.glob("core/*.c"), *FW.glob("host/*.c")))
    return subprocess.run([cc, *WARN, *extra, "-o", str(out), *sources], capture_output=True,
                          text=True, timeout=120)


@pytest.mark.subprocess
def test_c_core_passes_the_shared_vectors(tmp_path: Path) -> None:
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        pytest.fail("no C compiler (gcc) on PATH: the firmware core's host tests need one; "
                    "install gcc (e.g. apt-get install gcc) and rerun")
    exe = tmp_path / "test_core"
    build = _compile(cc, exe, SAN)
    if build.returncode != 0 and "sanitize" in build.stderr:
        build = _compile(cc, exe, [])  # toolchain without libasan/libubsan
    assert build.returncode == 0, f"the C core does not build:\n{build.stderr}"
    run = subprocess.run([str(exe), str(VECTORS)], capture_output=True, text=True, timeout=240)
    assert run.returncode == 0, f"C core host tests failed:\n{run.stdout}\n{run.stderr}"
    assert re.search(r"(?<!\d)0 failures", run.stdout), run.stdout
