"""`python _recording_faulty_vo2rig.py ARGS...`: `vo2rig ARGS...` with a fault-injecting
record disk.

The disk is full while the file named by $VO2RIG_TEST_DISK_FULL exists
($VO2RIG_TEST_DISK_ERRNO: the error, default ENOSPC; $VO2RIG_TEST_DISK_EVERYTHING=1: even
writes into allocated space fail, as on a failing device)."""

from __future__ import annotations

import errno
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from vo2rig.cli.main import main

from _recording_disk import FaultyDisk

if __name__ == "__main__":
    FaultyDisk(Path(os.environ["VO2RIG_TEST_DISK_FULL"]),
               err=getattr(errno, os.environ.get("VO2RIG_TEST_DISK_ERRNO", "ENOSPC")),
               everything=os.environ.get("VO2RIG_TEST_DISK_EVERYTHING") == "1").install()
    raise SystemExit(main(sys.argv[1:]))
