"""A weak stage in a campaign is calibrated at the peak it can hold (`calibrate --peak-C auto`)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from vo2rig.campaign.points import calibrate_draw
from vo2rig.campaign.runner import _calibration_task
from vo2rig.campaign.spec import _calibration_settings, load_campaign

REPO = Path(__file__).resolve().parents[2]


def test_a_directory_from_before_adapt_peak_ran_without_it() -> None:
    # so a directory whose weak draws were left `calibration-failed` does not pass for one
    # that calibrated them (a resume there is refused: "calibration settings" changed)
    assert _calibration_settings({"rate_C_per_s": 0.2})["adapt_peak"] is False
    assert _calibration_settings({"adapt_peak": True})["adapt_peak"] is True


@pytest.mark.slow
def test_a_weak_held_out_draw_calibrates_below_85C(tmp_path: Path) -> None:
    campaign = load_campaign(REPO / "config" / "campaigns" / "robustness.yaml")
    # held-out draw 34: ambient + offset + 1.2 A x gain = 77.5 C, below the cycles' 85 C
    v = campaign.family.draw(campaign.seed, 34).values
    assert v["ambient_C"] + v["heating_offset_C"] + 1.2 * v["heating_gain_C_per_A"] < 80
    task = _calibration_task(campaign, 34, str(tmp_path))
    # on shortened cycles (this slow stage follows its lowered peak at 0.3 C/s, not at
    # 0.5 C/s), without the reversal curves (the peak is lowered from the major loop's)
    task = dataclasses.replace(task, rate_C_per_s=0.3, hold_s=5.0, settle_s=10.0,
                               reversal_curves=False)
    adapted = calibrate_draw(task)
    assert adapted["ok"], adapted["error"]
    peak = adapted["figures"]["peak_C"]
    assert 70.0 <= peak < 80.0
    assert adapted["figures"]["max_error_um"] < 2.0
    fixed = calibrate_draw(dataclasses.replace(task, adapt_peak=False))
    assert not fixed["ok"] and fixed["figures"]["peak_C"] is None
    assert "the 85 C peak was not reached" in fixed["error"]
    assert f"--peak-C {peak:g}" in fixed["error"]


def test_campaign_tasks_run_with_one_blas_thread() -> None:
    import numpy as np
    from threadpoolctl import threadpool_info, threadpool_limits

    from vo2rig.campaign.points import BLAS_THREADS, _timed

    np.linalg.qr(np.ones((4, 4)))  # BLAS loaded

    @_timed
    def task(_: object) -> dict[str, object]:
        return {"threads": sorted({p["num_threads"] for p in threadpool_info()
                                   if p["user_api"] == "blas"})}

    with threadpool_limits(limits=2, user_api="blas"):
        out = task(None)
        after = {p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"}
    assert BLAS_THREADS == 1 and out["threads"] == [1]
    assert isinstance(out["cpu_s"], float)
    # the caller's own setting is back afterwards (2, or 1 on a one-core machine)
    assert after and after <= {1, 2}
