"""The smoke campaign's runs, computed once per session and shared by the campaign tests.

- `smoke`: the shipped smoke campaign (3 design draws x pid, hinf x step, multisine, shortened;
  `_campaign_helpers.smoke_text`: calibrated on shortened cycles) through the command line
  with two worker processes, scalar engine: the reference the other runs of it are compared
  with (`test_campaign_run.py`).
- `smoke_batch`: the same campaign with `engine: batch`, in-process (`InlinePool`, one
  slot), into a directory that holds draw 0's calibration already (the reference's file):
  stopped once a first point of draw 0 came back, before the batch calibration of draws 1
  and 2 did, then run again into the same directory. The batch engine's calibrations and table
  against the scalar ones, the weak draw's way through the scalar path, the resume
  (`test_campaign_batch_calibration.py`, `test_campaign_run.py`).

Under pytest-xdist a session fixture is computed once per worker: the tests that take these
share one group (`--dist loadgroup`), so they are computed once.
"""

from __future__ import annotations

import json
import shutil

import pytest

from vo2rig.campaign.points import calibrate_draws
from vo2rig.campaign.runner import read_points, run_campaign
from vo2rig.campaign.spec import load_campaign

from _campaign_helpers import BatchRun, InlinePool, Killed, SmokeRun, run_cli, smoke_text

SMOKE_FIXTURES = frozenset({"smoke", "smoke_batch"})


@pytest.fixture(scope="session")
def smoke(tmp_path_factory: pytest.TempPathFactory) -> SmokeRun:
    d = tmp_path_factory.mktemp("smoke")
    spec = d / "robustness-smoke.yaml"
    spec.write_text(smoke_text())
    out = d / "ref"
    res = run_cli(spec, out, "--workers", "2")
    return SmokeRun(spec, out, json.loads(res.stdout))


@pytest.fixture(scope="session")
def smoke_batch(tmp_path_factory: pytest.TempPathFactory, smoke: SmokeRun) -> BatchRun:
    d = tmp_path_factory.mktemp("smoke-batch")
    spec = d / "robustness-smoke.yaml"
    spec.write_text(smoke_text("engine: batch"))
    out = d / "batch"
    # draw 0 calibrated already: the scalar engine's file (the batch's of draws 1 and 2 are
    # to equal theirs too); its points and draws 1 and 2 are left to compute
    (out / "calibrations").mkdir(parents=True)
    shutil.copy(smoke.out / "calibrations" / "0.json", out / "calibrations")
    # one slot: the batch [1, 2] is submitted first, then a batch of draw 0's points, which
    # runs; the campaign is stopped once that came back, before the calibrations did
    killed = InlinePool(slots=1)
    killed.kill = lambda fn, _: fn is calibrate_draws or bool(killed.calls)
    with pytest.raises(Killed):
        run_campaign(load_campaign(spec), out, pool=killed, figures=False)
    before_points = read_points(out / "points.jsonl")
    before_cals = {p.name: p.read_bytes() for p in (out / "calibrations").glob("*.json")}
    again = InlinePool(slots=1)
    stats = run_campaign(load_campaign(spec), out, pool=again, figures=False)
    return BatchRun(spec, out, killed.calls, again.calls, before_points, before_cals, stats)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if SMOKE_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.xdist_group("campaign-smoke"))
