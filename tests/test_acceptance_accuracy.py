"""Accuracy acceptance: ``radareye track`` (exact CLI contract, issue 4) on captures of the independent
synthesizer ``tests/independent_synth.py``, scored against its own truth.

Captures (default waveform ``radareye/data/iwr6843_level.cfg``, radar 0.30 m above the inner bottom of a
4 cm radius, 10 cm deep container; surface, bottom, rim, table, TX->RX leakage at 3 cm of 1300 counts, as in
the real fixture frame, noise 25 counts):

- ``incremental``: static incremental filling 1 -> 4 -> 7 cm (30 static frames per level, 100-frame pours
  between, stream points but no interferer); scored on static frames settled 10 frames after a pour.
- ``pour-0db-14deg``: 15 static frames empty, a linear fill 0 -> 7 cm over 3.5 s (2 cm/s), 100 static
  frames; during the pour a gripper/cup echo 0 dB relative to the surface at 14 deg whose range crosses the
  surface's range at ~43 % of the pour.
- ``pour-6db-25deg``: same, interferer +6 dB at 25 deg.
- ``pour-6db-14deg``: same, interferer +6 dB at 14 deg (the spectrum path follows it; the default esprit stage
  resolves it).
- ``leakage-4000``: static 3.5 cm with the leakage at 4000 counts (~+5.5 dB over the surface), exact
  contract (no --container-height).
- ``pour-leakage-8000``: the 0 dB pour with the leakage at 8000 counts (~+11 dB over the surface).
- ``oil-pour``: the pour without interferer, oil (|Gamma| 0.23, eps_r 2.5): the bottom shows through at
  the apparent range (H - level) + 1.58 level, 4 dB stronger than the surface.

The bounds asserted are the measured numbers with margin (see the report for the exact values); the table of
every registered tracker is printed by ``test_every_tracker_table`` (``pytest -s``).
"""

from __future__ import annotations

import math
import zlib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from tests import independent_synth as synth

REPO = Path(__file__).resolve().parents[1]
CFG_TEXT = (REPO / "radareye" / "data" / "iwr6843_level.cfg").read_text()
HEIGHT_M = 0.30


def _pour() -> tuple[np.ndarray, np.ndarray]:
    return synth.static_then_fill(15, 175, 100, 0.0, 7.0)


CAPTURES = {
    "incremental": (lambda: synth.incremental_fill([1.0, 4.0, 7.0], 30, 100), synth.Scene(interferer_db=None)),
    "pour-0db-14deg": (_pour, synth.Scene(interferer_db=0.0)),
    "pour-6db-25deg": (_pour, synth.Scene(interferer_db=6.0, interferer_angle_rad=math.radians(25.0))),
    "pour-6db-14deg": (_pour, synth.Scene(interferer_db=6.0)),
    "leakage-4000": (lambda: (np.full(30, 3.5), np.zeros(30, dtype=int)), synth.Scene(leakage_counts=4000.0)),
    "pour-leakage-8000": (_pour, synth.Scene(interferer_db=0.0, leakage_counts=8000.0)),
    "oil-pour": (_pour, synth.Scene(interferer_db=None, gamma_liquid=0.23, liquid_eps_r=2.5)),
    "pour-12db-0deg": (_pour, synth.Scene(interferer_db=12.0, interferer_angle_rad=0.0)),
    "strong-rim": (_pour, synth.Scene(interferer_db=None, rim_rel=0.5)),
    "mid-pour-start": (lambda: synth.static_then_fill(1, 175, 60, 2.0, 7.0), synth.Scene(interferer_db=0.0)),
}


class _Runs:
    """Captures written once and CLI runs cached per (capture, tracker, extra options)."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.dirs: dict[str, Path] = {}
        self.results: dict[tuple[str, str, tuple[str, ...]], tuple[np.ndarray, np.ndarray, np.ndarray, str]] = {}

    def capture(self, name: str) -> Path:
        if name not in self.dirs:
            build, scene = CAPTURES[name]
            level, pouring = build()
            d = self.root / name
            synth.write_capture(d, CFG_TEXT, level, pouring, scene, seed=zlib.crc32(name.encode()))
            self.dirs[name] = d
        return self.dirs[name]

    def _run(self, key: tuple[str, str, tuple[str, ...]]) -> None:
        name, tracker, extra = key
        d = self.dirs[name]
        out = d / f"levels-{tracker}-{len(extra)}.csv"
        r = synth.run_cli(
            "track", "--source", "replay", "--adc", str(d / "capture.bin"), "--cfg", str(d / "capture.cfg"),
            "--radar-height", f"{HEIGHT_M}", "--container-radius", "0.04", "--tracker", tracker,
            "--output", str(out), "-q", *extra,
        )  # fmt: skip
        truth, pouring = synth.read_truth(d / "truth.csv")
        if r.returncode != 0:
            self.results[key] = (np.array([]), truth, pouring, r.stderr.strip())
            return
        header, frame, _, level = synth.parse_levels_csv(out.read_text())
        assert header == ["frame", "time_s", "level_cm"]
        np.testing.assert_array_equal(frame, np.arange(truth.size))
        self.results[key] = (level, truth, pouring, "")

    def get(self, keys: list[tuple[str, str, tuple[str, ...]]]) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, str]]:
        for k in keys:
            self.capture(k[0])
        todo = [k for k in dict.fromkeys(keys) if k not in self.results]
        with ThreadPoolExecutor(2) as ex:
            list(ex.map(self._run, todo))
        return [self.results[k] for k in keys]

    def one(self, name: str, tracker: str = "physics", *extra: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        level, truth, pouring, err = self.get([(name, tracker, tuple(extra))])[0]
        assert not err, err
        return level, truth, pouring


@pytest.fixture(scope="session")
def runs(tmp_path_factory: pytest.TempPathFactory) -> _Runs:
    return _Runs(tmp_path_factory.mktemp("acceptance-accuracy"))


def _stats(level: np.ndarray, truth: np.ndarray, mask: np.ndarray) -> dict[str, float]:
    return synth.error_stats(level, truth, mask)


def _fmt(s: dict[str, float]) -> str:
    return f"median {s['median']:.3f} p95 {s['p95']:.3f} max {s['max']:.3f} cm, {s['empty']} empty"


# ---------------------------------------------------------------------------------------------------------
# Default tracker (physics)
# ---------------------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_physics_static_incremental_filling(runs: _Runs) -> None:
    level, truth, pouring = runs.one("incremental")
    s_static = _stats(level, truth, synth.settled_static(pouring))
    s_pour = _stats(level, truth, pouring == 1)
    print(f"incremental physics: static {_fmt(s_static)}; pouring {_fmt(s_pour)}")
    assert s_static["empty"] == 0 and s_pour["empty"] == 0
    assert s_static["median"] < 0.3
    assert s_static["p95"] < 0.8
    assert s_pour["median"] < 0.5


@pytest.mark.slow
def test_physics_pour_with_0db_interferer_keeps_lock_where_peak_jumps(runs: _Runs) -> None:
    (lv_phy, truth, pouring, e1), (lv_peak, _, _, e2) = runs.get(
        [("pour-0db-14deg", "physics", ()), ("pour-0db-14deg", "peak", ())]
    )
    assert not e1 and not e2, e1 + e2
    s_phy = _stats(lv_phy, truth, pouring == 1)
    s_peak = _stats(lv_peak, truth, pouring == 1)
    print(f"pour 0 dB @14 deg: physics {_fmt(s_phy)}; peak {_fmt(s_peak)}")
    # measured with the esprit stage (default): median 0.052, p95 0.16, max 0.28 cm (spectrum path: 0.47 / 1.55)
    assert s_phy["median"] < 0.2
    assert s_phy["p95"] < 1.0
    assert s_phy["max"] < 2.0
    assert s_peak["p95"] > 5.0  # the interferer really captures the argmax: the scene is a real test
    after = _stats(lv_phy, truth, synth.settled_static(pouring, 20) & (np.arange(truth.size) > 100))
    assert after["median"] < 0.3


@pytest.mark.slow
def test_physics_pour_with_6db_interferer_at_25deg(runs: _Runs) -> None:
    level, truth, pouring = runs.one("pour-6db-25deg")
    s = _stats(level, truth, pouring == 1)
    print(f"pour 6 dB @25 deg: physics {_fmt(s)}")
    assert s["median"] < 0.2  # measured 0.037 (p95 0.12, max 0.34)
    assert s["max"] < 2.0


@pytest.mark.slow
def test_physics_pour_with_6db_interferer_at_14deg(runs: _Runs) -> None:
    level, truth, pouring = runs.one("pour-6db-14deg")
    s = _stats(level, truth, pouring == 1)
    print(f"pour 6 dB @14 deg: physics {_fmt(s)}")
    # the interferer's range crosses the surface's inside one range bin, 14 deg off boresight: the spectrum path
    # follows it (median 1.02, p95 5.7 cm with --measure none); the esprit stage resolves the two echoes
    # (measured 0.033 / 0.12 / max 0.17 cm)
    assert s["median"] < 0.2
    assert s["p95"] < 1.0
    assert s["max"] < 2.0


@pytest.mark.slow
def test_physics_pour_with_12db_interferer_on_boresight(runs: _Runs) -> None:
    """A +12 dB interferer straight below the radar (no angle to tell it by) whose range crosses the surface's:
    the resolved echoes count alike in the path's cost, so the rate bound and monotone filling keep the
    surface (measured 0.047 / 1.22 / max 1.64 cm; on the same scene with another noise seed, weighting the
    candidates by amplitude, the earlier default, the path followed the interferer: p95 7.4 cm)."""
    level, truth, pouring = runs.one("pour-12db-0deg")
    s = _stats(level, truth, pouring == 1)
    print(f"pour 12 dB @0 deg: physics {_fmt(s)}")
    assert s["median"] < 0.2
    assert s["p95"] < 1.5
    assert s["max"] < 2.0


@pytest.mark.slow
def test_physics_strong_rim_without_container_height(runs: _Runs) -> None:
    """Exact contract (no --container-height), the rim 2.5x stronger than before (each rim point 0.5 of the
    surface's echo): the empty container's start is the farthest strong echo (the bottom), not the strongest
    (the rim; 9.6 cm off for the whole capture when it started there). Measured: static 0.003, pouring 0.028 /
    0.15 / max 0.30 cm."""
    level, truth, pouring = runs.one("strong-rim")
    s_static = _stats(level, truth, synth.settled_static(pouring))
    s_pour = _stats(level, truth, pouring == 1)
    print(f"strong rim: static {_fmt(s_static)}; pouring {_fmt(s_pour)}")
    assert s_static["median"] < 0.1 and s_static["max"] < 1.0
    assert s_pour["median"] < 0.2 and s_pour["max"] < 2.0


@pytest.mark.slow
def test_capture_starting_mid_pour(runs: _Runs) -> None:
    """The capture starts while the level already rises (one still frame at 2 cm): the pre-pour frames the
    static start averages are not static and the moving surface cancels in their coherent mean. Measured:
    pouring median 0.051, max 0.32 cm (single frames read the rim, 9 cm off, while the start reported the
    nearest candidate however far from the start's cell)."""
    level, truth, pouring = runs.one("mid-pour-start")
    s = _stats(level, truth, pouring == 1)
    print(f"mid-pour start: physics {_fmt(s)}")
    assert s["empty"] == 0
    assert s["median"] < 0.2 and s["max"] < 2.0


@pytest.mark.slow
def test_physics_reacquires_after_strong_interferer_leaves(runs: _Runs) -> None:
    """After losing lock to the +6 dB interferer, the surface is found again once the interferer has gone:
    within 1.5 s of the pour's end the error falls below 0.5 cm for good (measured: see the printout)."""
    level, truth, pouring = runs.one("pour-6db-14deg")
    end = int(np.flatnonzero(pouring)[-1]) + 1
    bad = np.flatnonzero(~(np.abs(level - truth) < 0.5))
    first_good = int(bad[-1]) + 1 if bad.size else 0
    delay_s = max(first_good - end, 0) * 0.020
    print(f"6 dB @14 deg: locked again {delay_s:.2f} s after the pour ended")
    assert first_good < truth.size
    assert delay_s < 1.5


def test_strong_leakage_under_the_exact_contract(runs: _Runs) -> None:
    """Exact contract (no --container-height): the default range window starts at 6 cm, inside the Hann main
    lobe of the 3 cm leakage. At HEAD d2ac557 a leakage above ~1.3x the surface echo won the static start
    (argmax on the window's first cell) and the level read H - 6 cm = 24 cm on every frame; it passes with
    the start taken from an interior range peak (``strongest_interior_peak`` in radareye/track/physics.py)."""
    level, truth, _ = runs.one("leakage-4000")
    s = _stats(level, truth, np.ones(truth.size, dtype=bool))
    print(f"leakage 4000 counts, exact contract: physics {_fmt(s)}")
    assert s["median"] < 0.5


@pytest.mark.slow
def test_static_after_pour_with_strong_leakage(runs: _Runs) -> None:
    level, truth, pouring = runs.one("pour-leakage-8000")
    s = _stats(level, truth, synth.settled_static(pouring))
    print(f"pour with leakage 8000 counts: static {_fmt(s)}")
    assert s["p95"] < 1.0


@pytest.mark.slow
def test_oil_pour(runs: _Runs) -> None:
    level, truth, pouring = runs.one("oil-pour")
    s_static = _stats(level, truth, synth.settled_static(pouring))
    s_pour = _stats(level, truth, pouring == 1)
    print(f"oil pour: static {_fmt(s_static)}; pouring {_fmt(s_pour)}")
    # the bottom seen through the oil (4 dB over the surface, within about a bin of it) lies beyond the radar
    # height, where no surface can be, so the stage's resolved echoes leave it out: measured static 0.004,
    # pouring 0.064 cm median (spectrum path, --measure none: 1.2 / 1.2 cm)
    assert s_static["median"] < 0.1 and s_pour["median"] < 0.4


def test_strong_leakage_with_container_height_is_fine(runs: _Runs) -> None:
    """The same capture with --container-height (the range window then starts at the rim)."""
    level, truth, _ = runs.one("leakage-4000", "physics", "--container-height", "0.10")
    s = _stats(level, truth, np.ones(truth.size, dtype=bool))
    print(f"leakage 4000 counts, --container-height 0.10: physics {_fmt(s)}")
    assert s["median"] < 0.5


# ---------------------------------------------------------------------------------------------------------
# The 0 dB pour on other waveforms and mounts (default tracker, exact contract)
# ---------------------------------------------------------------------------------------------------------


def _fixture_cfg(name: str) -> str:
    from tests.conftest import fixture_path

    return fixture_path(f"cfg/xwr_raw_ros/{name}").read_text()


def _variant_cfg(name: str) -> str:
    from tests import test_acceptance_cli as cli

    return {
        "default": lambda: CFG_TEXT,
        "ods-range-3tx-128": lambda: _fixture_cfg("6843ods_range_v0.cfg"),
        "aop-range-3tx-224": lambda: _fixture_cfg("6843aop_range_v0.cfg"),
        "slope-100": cli._slope100_text,
        "i-first-2tx-16loops": cli._i_first_2tx_text,
    }[name]()


#: name -> (cfg variant, scene, bound on the pouring median |error| [cm]); measured medians in the comments
POUR_VARIANTS = {
    # pouring medians measured with the default esprit stage (in brackets: the spectrum path, --measure none)
    "aop-range-3tx-224": ("aop-range-3tx-224", synth.Scene(interferer_db=0.0), 0.3),  # 0.047 (0.44)
    "ods-range-3tx-128": ("ods-range-3tx-128", synth.Scene(interferer_db=0.0), 1.0),  # 0.063 (1.55; 11 cm bin)
    "slope-100": ("slope-100", synth.Scene(interferer_db=0.0), 0.3),  # 0.052 (0.99; 5.9 cm bin)
    "i-first-2tx-16loops": ("i-first-2tx-16loops", synth.Scene(interferer_db=0.0), 0.3),  # 0.055 (0.40)
    "height-0.25": ("default", synth.Scene(interferer_db=0.0, radar_height_m=0.25, container_height_m=0.08), 0.3),
    "offset-2cm": ("default", synth.Scene(interferer_db=0.0, lateral_offset_m=0.02), 0.3),  # 0.032 (0.55)
    "noise-100": ("default", synth.Scene(interferer_db=0.0, noise_std=100.0), 0.3),  # 0.040 (0.42)
    "height-0.40": ("default", synth.Scene(interferer_db=0.0, radar_height_m=0.40), 0.3),  # 0.051 (0.44)
}


def _track_variant_pour(
    text: str, scene: synth.Scene, seed: int, tmp_path: Path
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A 0.3 s static, 3.5 s 0 -> 7 cm fill, 2 s static capture on the waveform ``text`` through ``radareye track``
    (replay, the contract's geometry); checks the CSV's header and frame numbers. Returns (truth level [cm],
    pouring flags, estimated level [cm]) per frame."""
    period_s = synth.parse_waveform(text).period_s
    level, pouring = synth.static_then_fill(
        int(round(0.3 / period_s)), int(round(3.5 / period_s)), int(round(2.0 / period_s)), 0.0, 7.0
    )
    synth.write_capture(tmp_path, text, level, pouring, scene, seed=seed)
    r = synth.run_cli(
        "track", "--source", "replay", "--adc", str(tmp_path / "capture.bin"), "--cfg", str(tmp_path / "capture.cfg"),
        "--radar-height", f"{scene.radar_height_m}", "--container-radius", f"{scene.container_radius_m}",
        "--output", str(tmp_path / "levels.csv"), "-q",
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    header, frame, _, est = synth.parse_levels_csv((tmp_path / "levels.csv").read_text())
    assert header == ["frame", "time_s", "level_cm"]
    np.testing.assert_array_equal(frame, np.arange(level.size))
    return level, pouring, est


@pytest.mark.slow
@pytest.mark.parametrize("name", list(POUR_VARIANTS))
def test_physics_pour_on_variant(name: str, tmp_path: Path) -> None:
    """0 dB pour on another waveform/mount. ``height-0.40`` starts with an empty container whose bottom echo
    (~1000 counts) is weaker than the leakage (1300 counts, as in the real fixture frame) at the 6 cm edge of
    the default window: at HEAD d2ac557 the tracker started there (34.0 cm = H - 6 cm) for the whole pour."""
    cfg_name, scene, bound_cm = POUR_VARIANTS[name]
    level, pouring, est = _track_variant_pour(_variant_cfg(cfg_name), scene, 5, tmp_path)
    s_pour = _stats(est, level, pouring == 1)
    s_static = _stats(est, level, synth.settled_static(pouring))
    print(f"pour 0 dB on {name}: pouring {_fmt(s_pour)}; static {_fmt(s_static)}")
    assert s_pour["empty"] == 0
    assert s_pour["median"] < bound_cm
    if name != "ods-range-3tx-128":  # (11 cm range bin: the rim and the empty bottom inside one bin)
        assert s_pour["max"] < 2.0


@pytest.mark.slow
@pytest.mark.parametrize("cfg_name", ["i-first-2tx-16loops", "ods-range-3tx-128"])
def test_physics_pour_on_variant_with_6db_interferer(cfg_name: str, tmp_path: Path) -> None:
    """+6 dB interferer at 14 deg on two other waveforms. 2 TX / 16 loops: a noise-level static echo learned
    7 mm from where the surface settles takes the settled surface's energy once H1 releases every static
    amplitude (static after the pour 0.66 cm, a known weakness; EspritStage's ``h1_release_rel`` option
    holds it: 0.27 cm with 1, but it is off by default, see its docstring).
    ODS, 128 samples at 50 ms: ten "pre-pour" frames reached 0.2 s into the pour (pouring median 1.08 cm; with
    the pre-pour period capped at 0.18 s: 0.10 cm)."""
    scene = synth.Scene(interferer_db=6.0, interferer_angle_rad=math.radians(14.0))
    level, pouring, est = _track_variant_pour(_variant_cfg(cfg_name), scene, 7, tmp_path)
    s_pour = _stats(est, level, pouring == 1)
    s_static = _stats(est, level, synth.settled_static(pouring))
    print(f"6 dB @14 deg on {cfg_name}: pouring {_fmt(s_pour)}; static {_fmt(s_static)}")
    assert s_pour["median"] < 0.3 and s_static["median"] < 1.0


# ---------------------------------------------------------------------------------------------------------
# Every registered tracker: the table (printed) and the CSV contract
# ---------------------------------------------------------------------------------------------------------


def _registered_trackers() -> list[str]:
    from radareye.track.base import TRACKERS

    return list(TRACKERS)


@pytest.mark.slow
def test_every_tracker_table(runs: _Runs) -> None:
    trackers = _registered_trackers()
    names = ["incremental", "pour-0db-14deg", "pour-6db-14deg"]
    keys = [(n, t, ()) for n in names for t in trackers]
    results = runs.get(keys)
    print()
    print(f"{'capture':<16} {'tracker':<14} {'segment':<8} {'median':>8} {'p95':>8} {'max':>8} {'empty':>6}")
    unavailable = []
    for (name, tracker, _), (level, truth, pouring, err) in zip(keys, results, strict=True):
        if err:
            print(f"{name:<16} {tracker:<14} unavailable: {err.splitlines()[-1]}")
            unavailable.append((tracker, err))
            continue
        for seg, mask in (("static", synth.settled_static(pouring)), ("pouring", pouring == 1)):
            s = _stats(level, truth, mask)
            print(
                f"{name:<16} {tracker:<14} {seg:<8} {s['median']:8.3f} {s['p95']:8.3f} {s['max']:8.3f} {s['empty']:6d}"
            )
            assert s["empty"] == 0, (name, tracker)
    # a tracker may only be unavailable for its trained model (missing, or made for another grid), with a
    # one-line error; then it is scored with --container-height, the set-up its model may have been made for
    for _tracker, err in unavailable:
        assert "Traceback" not in err and len(err.splitlines()) == 1, err
        assert "model" in err, err
    for tracker in dict.fromkeys(t for t, _ in unavailable):
        for name in names:
            level, truth, pouring, err2 = runs.get([(name, tracker, ("--container-height", "0.10"))])[0]
            if err2:
                print(f"{name:<16} {tracker:<14} with --container-height 0.10 also unavailable: {err2}")
                continue
            for seg, mask in (("static", synth.settled_static(pouring)), ("pouring", pouring == 1)):
                s = _stats(level, truth, mask)
                print(
                    f"{name:<16} {tracker + '+ch':<14} {seg:<8} {s['median']:8.3f} {s['p95']:8.3f} {s['max']:8.3f} "
                    f"{s['empty']:6d}"
                )
