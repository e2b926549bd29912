"""Start-up cost of a `vo2rig` command: this tree against a baseline commit, side by side.

The baseline is exported with `git archive` into a temporary directory and run with the same
Python (the same venv and packages) through PYTHONPATH, so only vo2rig's own code differs.
Runs alternate between the two trees (the order flips every round, so a load spike hits both
alike); each side reports its best and median wall time and CPU time (user + sys of the child).

    .venv/bin/python bench/startup.py                      # simulate multisine --controller hinf
    .venv/bin/python bench/startup.py --runs 7 --importtime
    .venv/bin/python bench/startup.py --baseline HEAD~3 -- check-config
    .venv/bin/python bench/startup.py --cli              # --help, status, check-config

Every table has a third row, `python -c pass` in the same venv: the interpreter's own start-up,
the floor no command can go below, timed in the same rounds.

Each tree runs with its own config (`--config <tree>/config/rig.yaml` is added to commands
that take it) and writes its runs into a temporary directory.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BASELINE = "e40e1aa"  # before the lazy rig-check limits and model-file numpy
DEFAULT_COMMAND = ["simulate", "multisine", "--controller", "hinf"]
TAKES_CONFIG_AND_OUT = {"simulate"}
TAKES_CONFIG = {"check-config"}


@dataclass
class Side:
    name: str
    tree: Path
    wall_s: list[float] = field(default_factory=list)
    cpu_s: list[float] = field(default_factory=list)


def export(rev: str, into: Path) -> Path:
    """The tree of `rev` as files under `into` (no .git)."""
    archive = subprocess.run(["git", "-C", str(REPO), "archive", "--format=tar", rev],
                             check=True, capture_output=True).stdout
    tar_path = into / "baseline.tar"
    tar_path.write_bytes(archive)
    tree = into / "baseline"
    with tarfile.open(tar_path) as tar:
        tar.extractall(tree, filter="data")
    return tree


def command_for(tree: Path, command: list[str], runs: Path) -> list[str]:
    cmd = [sys.executable, "-m", "vo2rig", *command]
    if command and command[0] in TAKES_CONFIG_AND_OUT:
        cmd += ["--config", str(tree / "config" / "rig.yaml"), "--out", str(runs)]
    elif command and command[0] in TAKES_CONFIG:
        cmd += ["--config", str(tree / "config" / "rig.yaml")]
    return cmd


def env_for(tree: Path) -> dict[str, str]:
    # PYTHONPATH comes before site-packages (and the editable install's finder)
    return {**os.environ, "PYTHONPATH": str(tree)}


# the commands a shell user and the tests start most, each with the exit code it gives here
# (`status` with no daemon: 3)
CLI_COMMANDS = (["--help"], ["status"], ["check-config"])
CLI_EXIT = {"status": 3}
BARE = "python -c pass"


def run_once(side: Side, command: list[str], runs: Path) -> None:
    cmd = ([sys.executable, "-c", "pass"] if side.name == BARE
           else command_for(side.tree, command, runs))
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=side.tree, env=env_for(side.tree),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    err = proc.stderr.read().decode() if proc.stderr else ""
    if side.name != BARE and proc.returncode != CLI_EXIT.get(command[0] if command else "", 0):
        raise SystemExit(f"{side.name}: {' '.join(cmd)} exited {proc.returncode}:\n{err}")
    side.wall_s.append(wall)
    side.cpu_s.append(usage.ru_utime + usage.ru_stime)


def which_vo2rig(tree: Path) -> str:
    """Where the child imports vo2rig from: proves PYTHONPATH selects the tree."""
    out = subprocess.run([sys.executable, "-c", "import vo2rig; print(vo2rig.__file__)"],
                         cwd=tree, env=env_for(tree), capture_output=True, text=True, check=True)
    return out.stdout.strip()


def import_profile(side: Side, command: list[str], runs: Path, top: int) -> None:
    """`python -X importtime`: total import time and the costliest top-level imports."""
    cmd = command_for(side.tree, command, runs)
    cmd.insert(1, "-X")
    cmd.insert(2, "importtime")
    err = subprocess.run(cmd, cwd=side.tree, env=env_for(side.tree), capture_output=True,
                         text=True, check=True).stderr
    rows = []
    for line in err.splitlines():
        if not line.startswith("import time:") or "|" not in line:
            continue
        _, cumulative, name = line.split("|")
        if cumulative.strip().isdigit() and not name.startswith("  "):  # top level only
            rows.append((int(cumulative) / 1e6, name.strip()))
    total = sum(s for s, _ in rows)
    print(f"  {side.name}: {total:.2f} s of imports (-X importtime, top level):")
    for s, name in sorted(rows, reverse=True)[:top]:
        print(f"    {s:6.2f} s  {name}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", default=BASELINE, help=f"git revision (default {BASELINE})")
    parser.add_argument("--runs", type=int, default=5, help="rounds (each runs both trees)")
    parser.add_argument("--importtime", action="store_true",
                        help="also profile each tree's imports once with -X importtime")
    parser.add_argument("--cli", action="store_true",
                        help="time each of " + ", ".join(" ".join(c) for c in CLI_COMMANDS))
    parser.add_argument("command", nargs="*", default=DEFAULT_COMMAND,
                        help="vo2rig arguments (default: %(default)s)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="vo2rig-startup-") as tmp:
        tmp_path = Path(tmp)
        base = Side(f"baseline {args.baseline}", export(args.baseline, tmp_path))
        cur = Side("this tree", REPO)
        for side in (base, cur):
            where = which_vo2rig(side.tree)
            if not where.startswith(str(side.tree)):
                raise SystemExit(f"{side.name}: vo2rig imported from {where}, not the tree")
        runs = tmp_path / "runs"
        for command in (CLI_COMMANDS if args.cli else [args.command]):
            sides = [Side(base.name, base.tree), Side(cur.name, cur.tree), Side(BARE, REPO)]
            compare(sides, command, runs, args.runs)
            if args.importtime:
                for side in sides[:2]:
                    import_profile(side, command, runs, top=6)
    return 0


def compare(sides: list[Side], command: list[str], runs: Path, rounds: int) -> None:
    """`rounds` interleaved runs of each side (the order rotates), then the table."""
    for i in range(rounds):
        for k in range(len(sides)):
            run_once(sides[(i + k) % len(sides)], command, runs)
    base, cur = sides[0], sides[1]
    print(f"vo2rig {' '.join(command)}: {rounds} runs each, interleaved")
    print(f"  {'':24s} {'wall best':>10s} {'wall median':>12s} {'cpu best':>10s}")
    for side in sides:
        median = statistics.median(side.wall_s)
        print(f"  {side.name:24s} {min(side.wall_s):9.3f}s {median:11.3f}s"
              f" {min(side.cpu_s):9.3f}s")
    print(f"  ratio this/baseline      {min(cur.wall_s) / min(base.wall_s):9.2f}x "
          f"{statistics.median(cur.wall_s) / statistics.median(base.wall_s):11.2f}x "
          f"{min(cur.cpu_s) / min(base.cpu_s):9.2f}x")


if __name__ == "__main__":
    raise SystemExit(main())
