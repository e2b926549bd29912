"""The wheel a lab installs works outside any checkout, on its built-in simulated rig.

The wheel is built from this tree (`python -m build`), installed into a fresh venv in a
temporary directory (its dependencies by pyproject's ranges, held to the lock's versions by a
constraints file of the lock's pins, so the test proves the wheel and not today's releases),
and used there, in an empty directory with no config of its own: the commands a newcomer
types, then `vo2rig init lab` and the calibrate -> design -> simulate path inside `lab/`.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import venv
from pathlib import Path

import pytest

from _lockfile import LOCK, pins

pytestmark = [pytest.mark.subprocess, pytest.mark.slow]
REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("wheel")
    subprocess.run([sys.executable, "-m", "build", "--no-isolation", "--wheel", "--outdir",
                    str(root / "dist"), str(REPO)], check=True, capture_output=True,
                   timeout=300)
    (wheel,) = (root / "dist").glob("vo2rig-*.whl")
    env_dir = root / "venv"
    venv.create(env_dir, with_pip=True)
    constraints = root / "constraints.txt"
    constraints.write_text("".join(f"{n}=={v}\n" for n, v in pins(LOCK.read_text()).items()))
    subprocess.run([str(env_dir / "bin" / "python"), "-m", "pip", "install", "--quiet",
                    "--disable-pip-version-check", "-c", str(constraints), str(wheel)],
                   check=True, capture_output=True, timeout=600)
    return env_dir / "bin"


def _run(bin_: Path, cwd: Path, *args: str, check: bool = True,
         ) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VO2RIG_CONFIG")}
    r = subprocess.run([str(bin_ / args[0]), *args[1:]], cwd=cwd, env=env,
                       capture_output=True, text=True, timeout=600)
    if check:
        assert r.returncode == 0, f"{' '.join(args)} exited {r.returncode}:\n{r.stderr[-3000:]}"
    return r


def test_the_wheel_runs_in_an_empty_directory_and_in_a_rig_directory_of_its_own(
        installed: Path, tmp_path: Path) -> None:
    empty = tmp_path / "empty"
    empty.mkdir()
    # imported from the venv, not from this checkout
    where = _run(installed, empty, "python", "-c", "import vo2rig; print(vo2rig.__file__)")
    assert str(installed.parent) in where.stdout and str(REPO) not in where.stdout
    assert _run(installed, empty, "vo2rig", "--version").stdout.startswith("vo2rig ")

    r = _run(installed, empty, "vo2rig", "simulate", "step", "--json")
    assert json.loads(r.stdout)["outcome"] == "completed"
    assert r.stderr.count("using the built-in simulated rig") == 1

    # the shortened experiments (the same commands and code): the full ones' 33 runs are
    # `make demo`'s, on the fresh machine
    r = _run(installed, empty, "vo2rig", "reproduce", "--out", "repro", "--json", "--no-figures",
             "--quick")
    rows = json.loads(r.stdout)
    assert rows and (empty / "repro" / "table.md").is_file()

    r = _run(installed, empty, "python", "-c",
             "import vo2rig; r = vo2rig.simulate('multisine', 'cascade'); print(r.outcome)")
    assert r.stdout.strip() == "completed"

    _run(installed, empty, "vo2rig", "init", "lab", "--driver", "sim")
    lab = empty / "lab"
    assert "ok" in _run(installed, lab, "vo2rig", "check-config").stdout
    _run(installed, lab, "vo2rig", "calibrate", "--json")
    assert (lab / "models" / "self_sensing.yaml").is_file()
    _run(installed, lab, "vo2rig", "design", "--controller", "cascade", "--json")
    assert (lab / "controllers" / "cascade.yaml").is_file()
    r = _run(installed, lab, "vo2rig", "simulate", "multisine", "--controller", "cascade",
             "--json")
    assert json.loads(r.stdout)["outcome"] == "completed"
    assert "built-in" not in r.stderr  # lab/rig.yaml was found, nothing fell back
