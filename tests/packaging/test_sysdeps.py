"""tools/sysdeps: each need checked by what provides it, only the missing ones installed.

The script runs with a PATH of stand-ins: `apt-get` records what it was asked to install (and
"installs" it by creating the command or file the need looks for), `id` says root, and `node`,
`npm`, `arm-none-eabi-gcc` exist or not as each case has them.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

pytestmark = pytest.mark.subprocess
SYSDEPS = Path(__file__).resolve().parents[2] / "tools" / "sysdeps"

# what installing each package provides, for the stand-in apt-get
PROVIDES = {"gcc-arm-none-eabi": "bin/arm-none-eabi-gcc", "nodejs": "bin/node",
            "npm": "bin/npm", "chromium": "bin/chromium", "debootstrap": "bin/debootstrap",
            "systemd-container": "bin/systemd-nspawn", "util-linux": "bin/nsenter",
            "libnewlib-arm-none-eabi": "newlib/libc.a"}


def _tool(path: Path, body: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("#!/bin/bash\n" + body + "\n")
    path.chmod(0o755)


def _machine(tmp: Path, have: set[str], apt_fails: set[str] = frozenset(),  # type: ignore[assignment]
             node_major: int = 20) -> Path:
    bin_ = tmp / "bin"
    bin_.mkdir()
    for name in ("bash", "mktemp", "rm", "cat", "mkdir", "touch", "chmod", "cp", "dirname"):
        os.symlink(shutil.which(name), bin_ / name)  # type: ignore[arg-type]
    _tool(bin_ / "id", 'echo 0')
    cases = "\n".join(f'    {pkg}) target="{tmp}/{prov}" ;;' for pkg, prov in PROVIDES.items())
    fails = " ".join(sorted(apt_fails))
    _tool(bin_ / "apt-get", f'''
echo "$*" >> "{tmp}/apt.log"
[ "$1" = update ] && exit 0
pkg="${{@: -1}}"
for f in {fails}; do [ "$f" = "$pkg" ] && {{ echo "E: held broken packages" >&2; exit 100; }}; done
case "$pkg" in
{cases}
esac
mkdir -p "$(dirname "$target")"
printf '#!/bin/bash\\necho v{node_major}.0.0\\n' > "$target"; chmod +x "$target"''')
    for need in have:
        _tool(tmp / PROVIDES[need], f"echo v{node_major}.0.0")
    return bin_


def _run(tmp: Path, bin_: Path, *tiers: str, ci: bool = True) -> subprocess.CompletedProcess[str]:
    env = {"PATH": str(bin_), "NEWLIB_LIBC": str(tmp / "newlib" / "libc.a"),
           **({"CI": "true"} if ci else {})}
    return subprocess.run(["/bin/bash", str(SYSDEPS), *tiers], env=env, capture_output=True,
                          text=True, timeout=30)


def _installed(tmp: Path) -> list[str]:
    log = tmp / "apt.log"
    lines = log.read_text().splitlines() if log.exists() else []
    return [line.split()[-1] for line in lines if line.startswith("install")]


def test_node_with_npm_bundled_gets_only_the_cross_compiler(tmp_path: Path) -> None:
    # a Node.js from another repository, npm inside it; Debian's npm would conflict
    bin_ = _machine(tmp_path, have={"nodejs", "npm"}, apt_fails={"npm"})
    r = _run(tmp_path, bin_, "firmware")
    assert r.returncode == 0, r.stdout + r.stderr
    assert _installed(tmp_path) == ["gcc-arm-none-eabi", "libnewlib-arm-none-eabi"]


def test_a_machine_with_neither_gets_debians_node_and_npm(tmp_path: Path) -> None:
    bin_ = _machine(tmp_path, have=set())
    r = _run(tmp_path, bin_, "firmware")
    assert r.returncode == 0, r.stdout + r.stderr
    assert _installed(tmp_path) == ["gcc-arm-none-eabi", "libnewlib-arm-none-eabi", "nodejs",
                                    "npm"]


def test_everything_present_installs_nothing_and_updates_nothing(tmp_path: Path) -> None:
    bin_ = _machine(tmp_path, have=set(PROVIDES))
    r = _run(tmp_path, bin_, "firmware", "web", "service")
    assert r.returncode == 0 and r.stdout == "", r.stdout + r.stderr
    assert not (tmp_path / "apt.log").exists()


def test_a_failed_install_is_one_line_naming_the_package_and_fails_under_ci(
        tmp_path: Path) -> None:
    bin_ = _machine(tmp_path, have={"nodejs", "npm", "gcc-arm-none-eabi",
                                    "libnewlib-arm-none-eabi"}, apt_fails={"chromium"})
    r = _run(tmp_path, bin_, "firmware", "web")
    assert r.returncode == 1
    failed = [line for line in r.stdout.splitlines() if "could not install" in line]
    assert len(failed) == 1 and "chromium" in failed[0]
    assert "run by hand: sudo apt-get install chromium" in failed[0]
    assert _run(tmp_path, bin_, "web", ci=False).returncode == 0  # named, not fatal off CI


def test_an_old_node_is_named_not_replaced(tmp_path: Path) -> None:
    bin_ = _machine(tmp_path, have={"nodejs", "npm", "gcc-arm-none-eabi",
                                    "libnewlib-arm-none-eabi"}, node_major=16)
    r = _run(tmp_path, bin_, "firmware")
    assert r.returncode == 1 and "older than 18" in r.stdout
    assert _installed(tmp_path) == []


def test_check_reports_without_installing(tmp_path: Path) -> None:
    bin_ = _machine(tmp_path, have=set())
    r = _run(tmp_path, bin_, "check", "web", ci=False)
    assert r.returncode == 1 and "missing chromium (package chromium)" in r.stdout
    assert not (tmp_path / "apt.log").exists()
