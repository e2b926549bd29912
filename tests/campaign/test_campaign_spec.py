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
])
def test_bad_campaigns(make, body: str, where: str, what: str) -> None:  # type: ignore[no-untyped-def]
    p = make(body)
    with pytest.raises(ConfigError) as exc:
        load_campaign(p)
    msg = str(exc.value)
    assert where in msg and what in msg, msg
