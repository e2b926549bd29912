"""Paired comparisons against several baselines: a fault is never a win."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

from vo2rig.campaign.points import METRICS
from vo2rig.campaign.summary import markdown, summarise


def _campaign(baselines: tuple[str, ...]) -> Any:
    spec = SimpleNamespace(experiments=("multisine",), controllers=("pid", "hinf-paper",
                                                                    "cascade"),
                           draws=4, first_draw=0, noise_seeds=(1,), unbounded_error_um=35.0)
    return SimpleNamespace(spec=spec, baselines=baselines, baseline=baselines[0], name="t",
                           family=SimpleNamespace(name="f"), seed_set="held-out", seed=1,
                           points=lambda: range(12))


def _row(draw: int, ctrl: str, rmse: float | None, outcome: str = "completed",
         cal_ok: bool = True, unbounded: bool = False) -> dict[str, Any]:
    return {"draw_index": draw, "noise_seed": 1, "experiment": "multisine", "controller": ctrl,
            "outcome": outcome, "cal_ok": cal_ok, "unbounded": unbounded,
            **dict.fromkeys(METRICS), "rmse_um": rmse}


ROWS = [
    # draw 0: cascade better than both
    _row(0, "pid", 2.0), _row(0, "hinf-paper", 3.0), _row(0, "cascade", 1.0),
    # draw 1: cascade faulted (never a win), pid completed, hinf-paper faulted too
    _row(1, "pid", 2.0), _row(1, "hinf-paper", None, "faulted"),
    _row(1, "cascade", None, "faulted"),
    # draw 2: cascade completed, the baselines unbounded / faulted: wins
    _row(2, "pid", 50.0, unbounded=True), _row(2, "hinf-paper", None, "faulted"),
    _row(2, "cascade", 5.0),
    # draw 3: calibration failed: not a pair
    *(_row(3, c, None, "calibration-failed", cal_ok=False)
      for c in ("pid", "hinf-paper", "cascade")),
]


def test_better_share_of_draws_counts_faults_as_losses() -> None:
    s = summarise(_campaign(("pid", "hinf-paper")), ROWS)
    assert s["baselines"] == ["pid", "hinf-paper"]
    cascade = s["experiments"][0]["controllers"][2]
    vs_pid = cascade["vs"]["pid"]["rmse_um"]
    assert (vs_pid["n_draws"], vs_pid["better_draws"]) == (3, 2)
    assert vs_pid["n"] == 2 and vs_pid["median"] == (-1.0 + -45.0) / 2  # both completed
    vs_h = cascade["vs"]["hinf-paper"]["rmse_um"]
    assert (vs_h["n_draws"], vs_h["better_draws"]) == (3, 2)
    # the old single-baseline figures are still there, over completed pairs
    assert cascade["vs_baseline"]["rmse_um"]["better_share"] == 1.0
    pid = s["experiments"][0]["controllers"][0]
    assert "vs_baseline" not in pid and set(pid["vs"]) == {"hinf-paper"}
    # pid wins draw 0 (2 < 3) and 1 (against a fault), not 2 (unbounded against a fault)
    assert pid["vs"]["hinf-paper"]["rmse_um"]["better_draws"] == 2
    md = markdown(s)
    assert "| cascade | pid | 67 % (" in md and "| cascade | hinf-paper | 67 % (" in md


def test_one_baseline_keeps_the_former_summary() -> None:
    s = summarise(_campaign(("pid",)), ROWS)
    assert "Paired, multisine" not in markdown(s)
    assert s["experiments"][0]["controllers"][2]["vs"].keys() == {"pid"}
