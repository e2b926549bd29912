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
    assert set(full.spec.controllers) == {"pid", "hinf-paper", "hinf", "hinf-integral"}
    assert set(full.spec.experiments) == {"step", "multisine", "multisine-noise"}
    assert len(full.points()) == 500 * 4 * 3
    assert len(smoke.points()) == len(set(p.id for p in smoke.points()))
    assert smoke.fingerprint != full.fingerprint
    # none of its controllers uses the hysteresis model: no reversal curves; batch points
    assert full.spec.calibration.reversal_curves is False and full.spec.engine == "batch"
    assert smoke.spec.calibration.reversal_curves is True  # the default: as `calibrate`


@pytest.mark.timeout(1200)  # two calibrations, one with the hysteresis fit: ~25 s CPU
def test_a_calibration_without_reversal_curves_fits_the_same_self_sensing_model() -> None:
    import dataclasses

    from vo2rig.campaign.points import calibrate_draw
    from vo2rig.campaign.runner import _calibration_task

    full = load_campaign(CAMPAIGNS / "robustness.yaml")
    task = _calibration_task(full, 0)
    assert task.reversal_curves is False
    without, with_ = (calibrate_draw(dataclasses.replace(task, reversal_curves=flag))
                      for flag in (False, True))
    assert without["ok"] and with_["ok"] and without["figures"] == with_["figures"]

    def sensing(text: str) -> list[str]:
        head = text.split("\nactuation:")[0].splitlines()
        return [x for x in head if not x.startswith(("created:", "recording:"))]

    assert sensing(without["model_text"]) == sensing(with_["model_text"])
    assert "\nactuation: null" in without["model_text"]
    assert "kind: preisach-temperature" in with_["model_text"]
    assert without["cpu_s"] < with_["cpu_s"] / 3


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
