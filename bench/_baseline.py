"""A baseline for the bench scripts: another revision of the package, measured beside this tree.

The baseline revision (default: the merge base with main) is exported with `git archive` into
a temporary directory; a bench module's `measure(repo, *args)` then runs in a child process
with that tree, or this one, first on `sys.path`, in A/B rounds so both see the same machine
load, and each figure is the smallest over the rounds.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tarfile
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]


def baseline_rev(rev: str | None) -> str:
    """`rev`, or the merge base of HEAD with main."""
    return rev or subprocess.run(["git", "-C", str(REPO), "merge-base", "HEAD", "main"],
                                 check=True, capture_output=True, text=True).stdout.strip()


def export(rev: str, into: Path) -> Path:
    """The package `vo2rig/` at `rev`, extracted under `into`; returns the tree's root."""
    archive = into / "base.tar"
    subprocess.run(["git", "-C", str(REPO), "archive", "-o", str(archive), rev, "vo2rig"],
                   check=True)
    with tarfile.open(archive) as tar:
        tar.extractall(into / "tree", filter="data")
    return into / "tree"


def measure_in(tree: Path, module: str, args: Sequence[Any]) -> dict[str, float]:
    """`bench/<module>.measure(REPO, *args)` in a child process importing vo2rig from `tree`
    (args must round-trip through repr)."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    code = (f"import sys, json, pathlib; sys.path.insert(0, {str(tree)!r}); "
            f"sys.path.insert(1, {str(REPO / 'bench')!r}); import {module}; "
            f"print(json.dumps({module}.measure(pathlib.Path({str(REPO)!r}), "
            f"*{tuple(args)!r})))")
    done = subprocess.run([sys.executable, "-c", code], env=env, check=True,
                          capture_output=True, text=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def ab_best(rev: str, module: str, args: Sequence[Any], rounds: int
            ) -> dict[str, dict[str, float]]:
    """{"baseline": ..., "this": ...}: each figure's smallest over `rounds` A/B rounds."""
    runs: dict[str, list[dict[str, float]]] = {"baseline": [], "this": []}
    with tempfile.TemporaryDirectory() as tmp:
        base = export(rev, Path(tmp))
        for _ in range(rounds):
            runs["baseline"].append(measure_in(base, module, args))
            runs["this"].append(measure_in(REPO, module, args))
    return {k: {m: min(r[m] for r in v) for m in v[0]} for k, v in runs.items()}
