"""Suite files: parsing, expansion into trials, and clear errors naming file and key."""

from __future__ import annotations

import pytest

from benchmarks.suite import SuiteError, available_suites, load_suite, parse_suite

GOOD = """
name = "t"
synth = "analytic"
trackers = ["physics", "peak"]
seeds = 2
base_seed = 100

[[group]]
name = "static"
role = "static-fill"
scenario = "static-fill-v1"
duration_s = 0.5
param = "scenario:static.level_m"
values = [0.0, 0.02]

[[group]]
name = "liquids"
role = "sweep"
scenario = "pour-basic-v1"
seeds = 1
overrides = { "synth:noise_figure_db" = 20.0 }
[[group.case]]
label = "oil"
overrides = { "scenario:liquid.name" = "oil" }
[[group.case]]
label = "fast"
scenario = "pour-fast-v1"
"""


def test_expansion_order_seeds_and_overrides() -> None:
    s = parse_suite(GOOD, "t.toml")
    trials = s.trials()
    # 2 levels x 2 seeds, then 2 cases x 1 seed
    assert [t.trial_id for t in trials] == [
        "static-c00-s100",
        "static-c00-s101",
        "static-c01-s100",
        "static-c01-s101",
        "liquids-c00-s100",
        "liquids-c01-s100",
    ]
    assert [t.index for t in trials] == list(range(6))
    assert trials[2].overrides_for("scenario") == {"static.level_m": 0.02}
    assert trials[2].case_value == 0.02 and trials[2].duration_s == 0.5
    oil, fast = trials[4], trials[5]
    assert oil.overrides_for("scenario") == {"liquid.name": "oil"}
    assert oil.overrides_for("synth") == {"noise_figure_db": 20.0}  # group overrides reach every case
    assert fast.scenario == "pour-fast-v1" and fast.overrides_for("scenario") == {}
    assert s.trials(seeds=3, trackers=["kalman"], synth="sionna")[0].trackers == ("kalman",)
    assert len(s.trials(seeds=3)) == 2 * 3 + 2 * 3
    assert len(s.sha256) == 64


@pytest.mark.parametrize(
    ("edit", "key"),
    [
        (lambda t: t.replace('role = "sweep"', 'role = "swept"'), "group[1].role"),
        (lambda t: t.replace('"synth:noise_figure_db"', '"synthh:noise_figure_db"'), "group[1].overrides.synthh"),
        (lambda t: t.replace("seeds = 2", "seeds = 0"), "seeds"),
        (lambda t: t.replace("duration_s = 0.5", "duration_s = -1"), "group[0].duration_s"),
        (lambda t: t.replace("values = [0.0, 0.02]", "values = []"), "group[0].values"),
        (lambda t: t.replace('scenario = "static-fill-v1"', ""), "group[0].scenario"),
        (lambda t: t.replace("base_seed = 100", "base_seed = 100\nbogus = 1"), "bogus"),
        (lambda t: t.replace('name = "liquids"', 'name = "static"'), "group[1].name"),
        (lambda t: t.replace('label = "fast"', 'label = "oil"'), "group[1]"),
    ],
)
def test_bad_suites_name_the_key(edit, key: str) -> None:
    with pytest.raises(SuiteError) as ei:
        parse_suite(edit(GOOD), "bad.toml")
    assert ei.value.path == "bad.toml"
    assert ei.value.key.startswith(key), (ei.value.key, str(ei.value))
    assert str(ei.value).startswith("bad.toml: ")


def test_not_toml_and_unknown_suite() -> None:
    with pytest.raises(SuiteError, match="not valid TOML"):
        parse_suite("name = [", "x.toml")
    with pytest.raises(SuiteError, match="unknown suite 'nope'"):
        load_suite("nope")


def test_shipped_suites_parse_and_use_known_scenarios() -> None:
    from sim.scenario import list_scenarios

    known = set(list_scenarios())
    names = [n for n in available_suites() if n != "latency"]
    for required in ("quick", "static-fill", "pour"):
        assert required in names
    assert any(n.startswith("sweep-") for n in names)
    for n in names:
        s = load_suite(n)
        assert s.name == n
        for t in s.trials():
            assert t.scenario in known, (n, t.trial_id, t.scenario)
    # the paper's incremental filling reaches 7.4 cm
    levels = [t.case_value for t in load_suite("static-fill").trials()]
    assert min(levels) == 0.0 and max(levels) == pytest.approx(0.074)
