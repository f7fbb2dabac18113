"""Scenario registry, loading, overrides and the errors for bad files (file and key named)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from radareye.errors import ConfigError, RadarEyeError
from sim.scenario import SCENARIOS, ScenarioError, list_scenarios, load_scenario

REQUIRED = ("pour-basic-v1", "pour-fast-v1", "pour-slow-v1", "static-fill-v1", "pour-pet-wide-v1", "pour-oil-v1")


def test_registry_holds_the_required_versioned_ids() -> None:
    for sid in REQUIRED:
        assert sid in SCENARIOS
        assert SCENARIOS[sid].name == f"{sid}.toml"
    assert list_scenarios() == sorted(SCENARIOS)
    for sid in list_scenarios():
        assert sid.rsplit("-", 1)[1].startswith("v")
        sc = load_scenario(sid)
        assert sc.id == sid
        assert sc.frame_rate_hz > 0 and sc.duration_s > 0
        assert sc.radar_height_m == sc.radar.height_m > sc.target.inner_height_m
        assert sc.container_radius_m == sc.target.inner_radius_m
        assert sc.n_frames == round(sc.duration_s * sc.frame_rate_hz)


def test_pour_basic_matches_the_issue() -> None:
    sc = load_scenario("pour-basic-v1")
    assert sc.duration_s == 10.0 and sc.frame_rate_hz == 50.0
    assert sc.liquid == "water"
    assert sc.target.material == "glass"
    assert sc.target.inner_radius_m == pytest.approx(0.04)
    assert not sc.is_static and sc.source is not None
    assert sc.pour.end_s <= sc.duration_s
    # the source holds more than 7 cm of the target's fill
    assert sc.source_initial_volume_ml > math.pi * 4.0**2 * 7.0
    assert load_scenario("pour-oil-v1").liquid == "oil"
    assert load_scenario("pour-pet-wide-v1").target.material == "pet"
    assert sc.pour.tilt_profile == "flow"
    fast, slow = load_scenario("pour-fast-v1"), load_scenario("pour-slow-v1")
    assert fast.pour.max_tilt_deg / fast.pour.tilt_s > 2 * sc.pour.max_tilt_deg / sc.pour.tilt_s
    assert slow.pour.max_tilt_deg / slow.pour.tilt_s < sc.pour.max_tilt_deg / sc.pour.tilt_s


def test_tilt_profile_phases() -> None:
    p = load_scenario("pour-basic-v1").pour
    assert p.tilt_deg_at(0.0) == 0.0
    assert p.tilt_deg_at(p.tilt_start_s - 1e-6) == 0.0
    assert p.tilt_deg_at(p.tilt_start_s + p.tilt_s / 2) == pytest.approx(p.max_tilt_deg / 2)  # linear
    assert p.tilt_deg_at(p.hold_start_s + p.hold_s / 2) == p.max_tilt_deg
    assert p.tilt_deg_at(p.retreat_start_s + 0.01) == 0.0
    s = load_scenario("pour-slow-v1", overrides={"pour.tilt_profile": "smooth"}).pour
    assert s.tilt_profile == "smooth"
    u = 0.25
    assert s.tilt_deg_at(s.tilt_start_s + u * s.tilt_s) == pytest.approx(
        s.max_tilt_deg * (0.5 - 0.5 * math.cos(math.pi * u))
    )


def test_static_fill_and_overrides() -> None:
    sc = load_scenario("static-fill-v1", overrides={"static.level_m": 0.03, "liquid.name": "milk"})
    assert sc.is_static and sc.source is None
    assert sc.target_initial_level_m == 0.03
    assert sc.liquid == "milk"
    assert sc.target_initial_volume_ml == pytest.approx(math.pi * 4.0**2 * 3.0)
    sc2 = load_scenario("pour-basic-v1", overrides={"seed": 9, "pour.max_tilt_deg": 60.0, "radar.tilt_deg": 5.0})
    assert (sc2.seed, sc2.pour.max_tilt_deg, sc2.radar.tilt_deg) == (9, 60.0, 5.0)
    assert load_scenario("pour-basic-v1").pour.max_tilt_deg != 60.0  # the file is not changed


def test_a_plan_longer_than_the_duration_extends_it() -> None:
    sc = load_scenario("pour-basic-v1", overrides={"pour.tilt_s": 8.0})
    assert sc.pour.end_s == pytest.approx(0.5 + 1.5 + 8.0 + 1.5 + 1.2 + 1.0)
    assert sc.duration_s == pytest.approx(sc.pour.end_s + 0.3)
    assert load_scenario("pour-basic-v1").duration_s == 10.0  # a plan that fits keeps the file's duration


def test_unknown_id_names_the_known_ones() -> None:
    with pytest.raises(ScenarioError, match="unknown scenario 'pour-nope-v1'.*pour-basic-v1") as exc:
        load_scenario("pour-nope-v1")
    assert isinstance(exc.value, ConfigError) and isinstance(exc.value, RadarEyeError)
    assert exc.value.field == "id"


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "bad-v1.toml"
    p.write_text(text)
    return p


BASE = (Path(__file__).resolve().parents[1] / "scenes" / "scenarios" / "pour-basic-v1.toml").read_text()


@pytest.mark.parametrize(
    "edit, key, reason",
    [
        (("inner_radius_m = 0.04\n", ""), "target.inner_radius_m", "missing key"),
        (('material = "glass"', 'material = "diamond"'), "target.material", "unknown value 'diamond'"),
        (("duration_s = 10.0", 'duration_s = "ten"'), "duration_s", "expected a number"),
        (("max_tilt_deg = 85.0", "max_tilt_deg = -3.0"), "pour.max_tilt_deg", "must be > 0"),
        (("fill_level_m = 0.074", "fill_level_m = 0.2"), "pour.fill_level_m", "above the rim"),
        (("lip_offset_m = 0.025", "lip_offset_m = 0.2"), "pour.lip_offset_m", "over the target's opening"),
        (("height_m = 0.30", "height_m = 0.05"), "radar.height_m", "above the rim"),
        (('name = "water"', 'name = "mercury"'), "liquid.name", "unknown value 'mercury'"),
        (("[radar]", "[radar]\ncolour = 3"), "radar.colour", "unknown key"),
        (("initial_volume_ml = 477.5", "initial_volume_ml = 5000.0"), "source.initial_volume_ml", "capacity"),
        (("seed = 1", "seed = 1.5"), "seed", "expected an integer"),
    ],
)
def test_malformed_file_names_file_and_key(tmp_path: Path, edit: tuple[str, str], key: str, reason: str) -> None:
    old, new = edit
    assert old in BASE
    p = _write(tmp_path, BASE.replace(old, new, 1))
    with pytest.raises(ScenarioError) as exc:
        load_scenario(p)
    msg = str(exc.value)
    assert str(p) in msg and key in msg and reason in msg, msg
    assert exc.value.field == key


def test_toml_syntax_error_names_the_line(tmp_path: Path) -> None:
    lines = BASE.splitlines()
    i = next(n for n, line in enumerate(lines) if line.startswith("duration_s"))
    lines[i] = "duration_s = = 10"
    p = _write(tmp_path, "\n".join(lines))
    with pytest.raises(ScenarioError, match="TOML syntax") as exc:
        load_scenario(p)
    assert exc.value.line_no == i + 1
    assert f"{p}:{i + 1}" in str(exc.value)


def test_bad_override_key_is_named() -> None:
    with pytest.raises(ScenarioError, match="liquid.colour: unknown override key"):
        load_scenario("pour-basic-v1", overrides={"liquid.colour": "red"})
    with pytest.raises(ScenarioError, match="static.level_m.*above the rim"):
        load_scenario("static-fill-v1", overrides={"static.level_m": 0.5})


def test_id_must_match_the_registered_file_name(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    p = tmp_path / "pour-other-v1.toml"
    p.write_text(BASE)
    monkeypatch.setitem(SCENARIOS, "pour-other-v1", p)
    with pytest.raises(ScenarioError, match="does not match the file name"):
        load_scenario("pour-other-v1")
