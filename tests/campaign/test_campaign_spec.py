"""Campaign files: refused before any point runs, with the file and key named."""

from __future__ import annotations

from pathlib import Path

import pytest

from vo2rig.campaign.spec import load_campaign
from vo2rig.config.schema import ConfigError

REPO = Path(__file__).resolve().parents[2]
CAMPAIGNS = REPO / "config" / "campaigns"


pytestmark = pytest.mark.slow  # each load checks the family's extremes: ~1 s here


def _campaign(tmp_path: Path, body: str) -> Path:
    p = tmp_path / "c.yaml"
    head = f"family: {REPO / 'config' / 'families' / 'lab-spread.yaml'}\ndraws: 2\n"
    p.write_text(head + ("" if "seed_set" in body else "seed_set: design\n") + body)
    return p


@pytest.fixture
def make(tmp_path: Path):  # type: ignore[no-untyped-def]
    return lambda body: _campaign(tmp_path, body)


def test_shipped_campaigns_load() -> None:
    smoke = load_campaign(CAMPAIGNS / "robustness-smoke.yaml")
    full = load_campaign(CAMPAIGNS / "robustness.yaml")
    assert full.seed_set == "held-out" and full.spec.draws == 500
    assert set(full.spec.controllers) == {"pid", "hinf-paper", "hinf", "hinf-integral",
                                          "cascade"}
    assert set(full.spec.experiments) == {"step", "multisine", "multisine-noise"}
    assert len(full.points()) == 500 * 5 * 3
    assert len(smoke.points()) == len(set(p.id for p in smoke.points()))
    assert smoke.fingerprint != full.fingerprint
    # calibrated as `calibrate` does (reversal curves: fitted self-sensing weights, cascade)
    assert full.spec.calibration.reversal_curves is True and full.spec.engine == "batch"
    assert smoke.spec.calibration.reversal_curves is True  # the default: as `calibrate`


def test_a_calibration_without_reversal_curves_keeps_the_assumed_self_sensing_weights() -> None:
    """A robustness draw's calibration with and without the reversal curves, on shortened
    cycles (`_campaign_helpers.CYCLES`). What leaving them out saves, on the campaign's
    cycles: `python bench/campaign.py --calibrations --campaign
    config/campaigns/robustness.yaml --draws 1` (CPU of each, side by side)."""
    import dataclasses

    from vo2rig.campaign.points import calibrate_draw
    from vo2rig.campaign.runner import _calibration_task

    from _campaign_helpers import CYCLES

    full = load_campaign(CAMPAIGNS / "robustness.yaml")
    task = _calibration_task(full, 0)
    assert task.reversal_curves is True
    task = dataclasses.replace(task, **CYCLES)
    without, with_ = (calibrate_draw(dataclasses.replace(task, reversal_curves=flag))
                      for flag in (False, True))
    assert without["ok"] and with_["ok"]
    # the polynomial is fitted on the major loop alone either way; the Preisach weights are
    # identified on the reversal curves only when they are recorded
    assert without["figures"]["max_error_um"] == with_["figures"]["max_error_um"]
    assert "identification: level-set" in without["model_text"]
    assert "identification: reversal-curves" in with_["model_text"]
    assert "\nactuation: null" in without["model_text"]
    assert "kind: preisach-temperature" in with_["model_text"]


@pytest.mark.parametrize(("body", "where", "what"), [
    ("controllers: [pid, temperature-pid]\nexperiments: [step]\n", "controllers[1]",
     "expected one of"),
    ("controllers: [pid, hinf]\nbaseline: hinf-paper\nexperiments: [step]\n", "baseline",
     "expected one of the campaign's controllers"),
    ("controllers: [pid]\nexperiments: [step]\noverrides: {multisine: {duration_s: 10}}\n",
     "overrides.multisine", "not one of the campaign's experiments"),
    ("controllers: [pid]\nexperiments: [sweep]\n", "experiments[0]",
     "expected a deflection experiment"),
    ("controllers: [pid]\nexperiments: [step]\noverrides: {step: {hold_s: -1}}\n",
     "experiments[0]", "hold_s"),
    ("controllers: [pid]\nexperiments: [nope]\n", "experiments[0]", "nope"),
    ("controllers: [pid, pid]\nexperiments: [step]\n", "controllers", "each entry once"),
    ("controllers: [pid]\nexperiments: [step]\npurpose: tuning\nseed_set: held-out\n",
     "seed_sets.held-out", "never used for tuning"),
    ("controllers: [cascade]\nexperiments: [step]\ncalibration: {reversal_curves: false}\n",
     "calibration.reversal_curves", "expected true with cascade"),
    ("controllers: [pid]\nexperiments: [step]\ncalibration: {rate_C_per_s: 0}\n",
     "calibration.rate_C_per_s", "expected a number >= 0.001"),
    ("controllers: [pid]\nexperiments: [step]\ncalibration: {reversal_curves: 1}\n",
     "calibration.reversal_curves", "expected"),
])
def test_bad_campaigns(make, body: str, where: str, what: str) -> None:  # type: ignore[no-untyped-def]
    p = make(body)
    with pytest.raises(ConfigError) as exc:
        load_campaign(p)
    msg = str(exc.value)
    assert where in msg and what in msg, msg


def _legacy_meta(campaign, spec_plain: dict) -> dict:  # type: ignore[no-untyped-def,type-arg]
    """campaign.json as the runner wrote it before `depends`: one fingerprint of everything."""
    import hashlib
    import json

    def sha(p: Path) -> str:
        return hashlib.sha256(p.read_bytes()).hexdigest() if p.exists() else "missing"

    exp_dir = REPO / "config" / "experiments"
    ctrl_dir = REPO / "config" / "controllers"
    data = {"campaign": spec_plain, "family": campaign.family.sha256,
            "experiments": {e: sha(exp_dir / f"{e}.yaml") for e in spec_plain["experiments"]},
            "controllers": {c: sha(ctrl_dir / f"{c}.yaml") for c in spec_plain["controllers"]},
            "sweep": sha(exp_dir / "sweep.yaml")}
    fp = hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()
    return {"fingerprint": fp, "seed": campaign.seed, "seed_set": campaign.seed_set,
            "spec": spec_plain}


def test_depends_extend_keeps_and_change_refuses(make) -> None:  # type: ignore[no-untyped-def]
    import json

    from vo2rig.campaign.spec import merge_depends
    from vo2rig.config.schema import to_plain

    small = load_campaign(make("controllers: [pid]\nexperiments: [step]\n"))
    old = {"depends": small.depends}
    grown = load_campaign(make("controllers: [pid, hinf, cascade]\nexperiments: [step, "
                               "multisine]\nnoise_seeds: [1, 2]\nbaselines: [pid]\n"))
    merged = merge_depends(grown, old, "out")
    assert set(merged["controllers"]) == {"pid", "hinf", "cascade"}
    assert merged["controllers"]["cascade"]["file"] == "designed per draw"
    # shrinking keeps what the finished points used, so adding it back is checked too
    assert set(merge_depends(small, {"depends": merged}, "out")["controllers"]) == {
        "pid", "hinf", "cascade"}
    for body, what in [
        ("controllers: [pid]\nexperiments: [step]\noverrides: {step: {hold_s: 5.0}}\n",
         r"experiment step \(file, overrides\)"),
        ("controllers: [pid]\nexperiments: [step]\nengine: batch\n",
         r"controller pid \(file, engine\)"),
        ("controllers: [pid]\nexperiments: [step]\nseed_set: 7\n", "the draws' seed"),
        ("controllers: [pid]\nexperiments: [step]\ncalibration: {hold_s: 1.0}\n",
         "calibration settings"),
    ]:
        with pytest.raises(ConfigError, match=what):
            merge_depends(load_campaign(make(body)), old, "out")
    # cascade's points computed scalar (before its batch form, whatever the engine) stay
    # scalar when the engine is switched: the directory keeps them, and their engine
    batch = load_campaign(make("controllers: [cascade]\nexperiments: [step]\nengine: batch\n"))
    assert batch.depends["controllers"]["cascade"]["engine"] == "batch"
    kept = merge_depends(batch, {"depends": load_campaign(
        make("controllers: [cascade]\nexperiments: [step]\n")).depends}, "out")
    assert kept["controllers"]["cascade"]["engine"] == "scalar"
    # but a directory whose cascade points ran batch does not go scalar
    with pytest.raises(ConfigError, match=r"controller cascade \(file, engine\)"):
        merge_depends(load_campaign(make("controllers: [cascade]\nexperiments: [step]\n")),
                      {"depends": batch.depends}, "out")
    # a directory of the former format (one fingerprint of the whole file) is taken over
    legacy = json.loads(json.dumps(to_plain(small.spec)))
    del legacy["baselines"]
    meta = _legacy_meta(small, legacy)
    assert set(merge_depends(grown, meta, "out")["controllers"]) == {"pid", "hinf", "cascade"}
    meta["fingerprint"] = "0" * 64  # its files changed since: refused
    with pytest.raises(ConfigError, match="holds another campaign"):
        merge_depends(grown, meta, "out")


def test_baselines(make) -> None:  # type: ignore[no-untyped-def]
    c = load_campaign(make("controllers: [pid, hinf-paper, cascade]\nexperiments: [step]\n"
                           "baselines: [pid, hinf-paper]\n"))
    assert c.baselines == ("pid", "hinf-paper") and c.baseline == "pid"
    assert load_campaign(make("controllers: [hinf, pid]\nexperiments: [step]\n")).baselines == (
        "hinf",)
    for body, where in [("baselines: [pid, nope]\n", "baselines[1]"),
                        ("baselines: [pid, pid]\n", "baselines"),
                        ("baseline: pid\nbaselines: [hinf-paper, pid]\n", "baselines")]:
        with pytest.raises(ConfigError, match=where.replace("[", r"\[")):
            load_campaign(make("controllers: [pid, hinf-paper]\nexperiments: [step]\n" + body))
