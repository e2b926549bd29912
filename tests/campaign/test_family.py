"""Plant families: strict schema, reproducible draws, seed sets, application to the rig."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vo2rig.config.rig import load_config
from vo2rig.config.schema import ConfigError
from vo2rig.plant.family import BY_NAME, PARAMETERS, Fixed, base_values, load_family

REPO = Path(__file__).resolve().parents[2]
FAMILIES = REPO / "config" / "families"


@pytest.fixture(scope="module")
def lab():  # type: ignore[no-untyped-def]
    return load_family(FAMILIES / "lab-spread.yaml")


def _write(tmp_path: Path, body: str) -> Path:
    (tmp_path / "rig.yaml").write_text((REPO / "config" / "rig.yaml").read_text())
    p = tmp_path / "fam.yaml"
    p.write_text("base: rig.yaml\nseed_sets: {design: 1, held-out: 2}\n" + body)
    return p


def test_nominal_is_the_rig_of_rig_yaml() -> None:
    fam = load_family(FAMILIES / "nominal.yaml")
    rig = load_config(REPO / "config" / "rig.yaml").rig
    assert fam.varying() == []
    for i in range(3):
        assert fam.apply(fam.draw("held-out", i)) == rig


def test_lab_spread_covers_the_brief(lab) -> None:  # type: ignore[no-untyped-def]
    d = lab.distributions
    assert d["hysteresis_gap_C"].bounds() == (3.0, 10.0)
    assert d["tau_heating_s"].bounds() == (18.0, 35.0)
    assert d["tau_cooling_s"].bounds() == (18.0, 35.0)
    assert d["dead_time_s"].bounds() == (0.2, 0.6)
    lo, hi = d["heating_gain_C_per_A"].bounds()
    assert lo == pytest.approx(50.55 * 0.85, abs=0.01) and hi == pytest.approx(50.55 * 1.15,
                                                                                abs=0.01)
    assert set(lab.seed_sets) == {"design", "held-out"}
    assert lab.seed_sets["design"] != lab.seed_sets["held-out"]


@pytest.mark.slow
def test_draw_depends_on_family_seed_index_only(lab) -> None:  # type: ignore[no-untyped-def]
    forward = [lab.draw("design", i).values for i in range(6)]
    backward = [lab.draw("design", i).values for i in reversed(range(6))][::-1]
    assert forward == backward
    again = load_family(FAMILIES / "lab-spread.yaml")
    assert again.draw("design", 4).values == forward[4]
    assert lab.draw("held-out", 4).values != forward[4]
    assert forward[0] != forward[1]


def test_one_parameter_change_leaves_the_others(tmp_path: Path) -> None:
    a = load_family(_write(tmp_path, "parameters:\n  ambient_C: {type: uniform, low: 21, "
                           "high: 27}\n  tau_heating_s: {type: uniform, low: 18, high: 35}\n"))
    b = load_family(_write(tmp_path, "parameters:\n  ambient_C: {type: uniform, low: 20, "
                           "high: 30}\n  tau_heating_s: {type: uniform, low: 18, high: 35}\n"))
    assert a.draw(7, 3).values["tau_heating_s"] == b.draw(7, 3).values["tau_heating_s"]
    assert a.draw(7, 3).values["ambient_C"] != b.draw(7, 3).values["ambient_C"]


def test_draw_applies_to_the_plant(lab) -> None:  # type: ignore[no-untyped-def]
    d = lab.draw("held-out", 0)
    rig = lab.apply(d)
    got = base_values(rig)
    for name, v in d.values.items():
        assert got[name] == pytest.approx(v, rel=1e-12, abs=1e-15), name
    th = rig.plant.thermal
    steps = th.dead_time_s / th.internal_step_s
    assert steps == round(steps)
    assert rig.plant.offsets.rtd_C == d.values["rtd_offset_C"]


_LAB = None


@pytest.mark.slow
@settings(max_examples=10)
@given(st.integers(0, 2**32 - 1), st.integers(0, 10_000))
def test_draws_within_bounds_and_valid(seed: int, index: int) -> None:
    global _LAB
    fam = _LAB = _LAB or load_family(FAMILIES / "lab-spread.yaml")
    d = fam.draw(seed, index)
    for name, v in d.values.items():
        lo, hi = fam.distributions[name].bounds()
        q = BY_NAME[name].quantum
        slack = 0.5 * q(to_plain_plant(fam)) if q else 0.0
        assert lo - slack <= v <= hi + slack and math.isfinite(v), name
    fam.apply(d)  # a valid rig config


def to_plain_plant(fam):  # type: ignore[no-untyped-def]
    from vo2rig.config.schema import to_plain

    return to_plain(fam.base.rig.plant)


def test_truncated_normal_stays_inside(tmp_path: Path) -> None:
    fam = load_family(_write(tmp_path, "parameters:\n  heating_gain_C_per_A: {type: normal, "
                             "mean: 50, sd: 20, low: 45, high: 55}\n"))
    vals = [fam.draw(1, i).values["heating_gain_C_per_A"] for i in range(200)]
    assert min(vals) >= 45 and max(vals) <= 55
    assert 49 < sum(vals) / len(vals) < 51


@pytest.mark.slow
def test_log_uniform_in_log_space(tmp_path: Path) -> None:
    fam = load_family(_write(tmp_path, "parameters:\n  insulating_ohm_at_20C: {type: "
                             "log-uniform, low: 1.0e4, high: 1.0e6}\n"))
    vals = [fam.draw(1, i).values["insulating_ohm_at_20C"] for i in range(400)]
    below = sum(v < 1e5 for v in vals) / len(vals)
    assert 0.4 < below < 0.6  # the geometric middle splits the draws


def test_tuning_refuses_held_out(lab) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ConfigError, match="never used for tuning"):
        lab.draw("held-out", 0, purpose="tuning")
    with pytest.raises(ConfigError, match="never used for tuning"):
        list(lab.draws(lab.seed_sets["held-out"], 2, purpose="tuning"))
    assert lab.draw("design", 0, purpose="tuning").seed_set == "design"
    with pytest.raises(ConfigError, match="no seed set 'tuned'"):
        lab.draw("tuned", 0)


@pytest.mark.parametrize(("body", "where", "what"), [
    ("parameters:\n  tau_s: {type: fixed, value: 3}\n", "parameters.tau_s", "unknown parameter"),
    ("parameters:\n  tau_heating_s: {type: uniform, low: 18, high: 5000}\n",
     "parameters.tau_heating_s.high", "physical range"),
    ("parameters:\n  tau_heating_s: {type: uniform, low: 30, high: 18}\n",
     "parameters.tau_heating_s.high", "expected more than low"),
    ("parameters:\n  heating_gain_C_per_A: {type: normal, mean: 50, sd: 3}\n",
     "parameters.heating_gain_C_per_A.low", "missing required key"),
    ("parameters:\n  ambient_C: {type: gaussian, mean: 25}\n", "parameters.ambient_C.type",
     "expected one of"),
    ("parameters:\n  ambient_C: {type: uniform, low: 20, high: 30, sd: 1}\n",
     "parameters.ambient_C.sd", "unknown key"),
    ("parameters:\n  insulating_ohm_at_20C: {type: log-uniform, low: 0, high: 10}\n",
     "parameters.insulating_ohm_at_20C.low", "expected a number > 0"),
    ("seed_sets: {tuning: 3}\n", "seed_sets", "defined twice"),
])
def test_schema_errors_name_file_and_key(tmp_path: Path, body: str, where: str,
                                         what: str) -> None:
    p = _write(tmp_path, body)
    with pytest.raises(ConfigError) as exc:
        load_family(p)
    msg = str(exc.value)
    assert str(p) in msg and where in msg and what in msg, msg


def test_unknown_seed_set_name(tmp_path: Path) -> None:
    p = tmp_path / "fam.yaml"
    (tmp_path / "rig.yaml").write_text((REPO / "config" / "rig.yaml").read_text())
    p.write_text("base: rig.yaml\nseed_sets: {design: 1, tuning: 2}\n")
    with pytest.raises(ConfigError, match=r"seed_sets.tuning: unknown seed set"):
        load_family(p)


def test_extreme_bounds_must_make_a_valid_rig(tmp_path: Path) -> None:
    # a lead that puts the early electronic lump below the Everett grid (0 C) is refused at
    # load, naming the family file and the parameter, before any draw is used
    p = _write(tmp_path, "parameters:\n  transition_center_C: {type: fixed, value: 20}\n"
               "  noncongruent_lead_C: {type: uniform, low: 0, high: 30}\n")
    with pytest.raises(ConfigError) as exc:
        load_family(p)
    msg = str(exc.value)
    assert f"{p}: parameters.noncongruent_lead_C" in msg and "center_C" in msg, msg


def test_every_parameter_reads_back_from_the_nominal_rig() -> None:
    rig = load_config(REPO / "config" / "rig.yaml").rig
    values = base_values(rig)
    assert list(values) == [p.name for p in PARAMETERS]
    assert values["tau_heating_s"] == 25.0 and values["hysteresis_gap_C"] == 5.0
    assert values["noncongruent_fraction"] == pytest.approx(0.06)
    fam = load_family(FAMILIES / "nominal.yaml")
    assert all(isinstance(fam.distributions[p.name], Fixed) for p in PARAMETERS)
