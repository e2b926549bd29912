"""The systemd unit: what the daemon relies on is set, and systemd accepts the file."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

UNIT = Path(__file__).resolve().parents[2] / "systemd" / "vo2rig.service"


def _settings() -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for line in UNIT.read_text().splitlines():
        line = line.strip()
        if line and not line.startswith(("#", "[")):
            key, _, value = line.partition("=")
            out.setdefault(key, []).append(value)
    return out


def test_unit_sets_notify_watchdog_restart_directories_and_hardening() -> None:
    s = _settings()
    for key, value in {
        "Type": "notify", "NotifyAccess": "main", "Restart": "on-failure", "User": "vo2rig",
        "SupplementaryGroups": "dialout", "RuntimeDirectory": "vo2rig",
        "StateDirectory": "vo2rig", "ConfigurationDirectory": "vo2rig",
        "ProtectSystem": "strict", "NoNewPrivileges": "yes", "PrivateTmp": "yes",
        "ProtectHome": "yes", "PrivateNetwork": "yes", "RestrictAddressFamilies": "AF_UNIX",
        "KillSignal": "SIGTERM",
    }.items():
        assert s.get(key) == [value], key
    assert s["WatchdogSec"][0].endswith("s") and float(s["WatchdogSec"][0][:-1]) <= 10
    assert "vo2rig daemon --config /etc/vo2rig/rig.yaml" in s["ExecStart"][0]


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="systemd-analyze not installed")
@pytest.mark.subprocess
def test_systemd_analyze_verify_is_silent() -> None:
    # verify exits 0 on unknown keys and only warns: any output at all is a failure
    proc = subprocess.run(["systemd-analyze", "verify", str(UNIT)], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 0 and proc.stdout == proc.stderr == "", proc.stdout + proc.stderr
