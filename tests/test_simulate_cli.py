"""`radareye simulate` writes a complete capture; `--source sim` streams the same frames."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from radareye.cli.main import main
from radareye.config import default_config, parse_cfg
from radareye.io.conformance import check_source
from radareye.io.replay import ReplaySource

pytest.importorskip("mujoco")

FRAMES = 12


@pytest.fixture(scope="module")
def capture(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim") / "cap"
    rc = main(
        ["simulate", "--scenario", "pour-basic-v1", "--seed", "3", "--frames", str(FRAMES), "--out", str(out), "-q"]
    )
    assert rc == 0
    return out


def test_simulate_writes_the_four_files(capture):
    for name in ("capture.cfg", "capture.bin", "truth.csv", "scene.json"):
        assert (capture / name).is_file(), name
    cfg = parse_cfg(capture / "capture.cfg")
    assert cfg == default_config()
    assert (capture / "capture.bin").stat().st_size == FRAMES * cfg.bytes_per_frame
    meta = json.loads((capture / "scene.json").read_text())
    assert meta["radar_height_m"] == pytest.approx(0.30)
    assert meta["container_radius_m"] == pytest.approx(0.04)
    assert meta["scenario"] == "pour-basic-v1" and meta["seed"] == 3 and meta["synth"] == "analytic"
    assert meta["frames"] == FRAMES and "mujoco" in meta["versions"]
    rows = list(csv.DictReader(open(capture / "truth.csv")))
    assert [int(r["frame"]) for r in rows] == list(range(FRAMES))
    assert float(rows[1]["time_s"]) == pytest.approx(cfg.frame_period_s)


def test_sim_source_streams_the_same_frames(capture):
    from sim.source import SimSource

    replay = [f.adc for f in ReplaySource(capture / "capture.bin", capture / "capture.cfg")]
    with SimSource("pour-basic-v1", seed=3, frames=FRAMES) as src:
        frames = check_source(src, max_frames=FRAMES)
        assert src.radar_height_m == pytest.approx(0.30)
        assert src.metadata["container_radius_m"] == pytest.approx(0.04)
    assert len(frames) == FRAMES
    for a, b in zip(replay, frames, strict=True):
        np.testing.assert_array_equal(a, b.adc)
    # the simulated signal is real: the empty glass's bottom (30 cm) and its rim (20.4 cm) stand out of the noise
    prof = np.abs(np.fft.fft(frames[0].adc.astype(complex) * np.hanning(256), axis=-1)).sum(axis=(0, 1))
    cfg = default_config()
    floor = np.median(prof[128:])
    for range_m in (0.30, 0.204):
        b = range_m / cfg.range_resolution_m
        near = prof[int(np.floor(b)) : int(np.ceil(b)) + 1]
        assert near.max() > 30 * floor, range_m
    # a different seed gives different noise
    with SimSource("pour-basic-v1", seed=4, frames=1) as other:
        assert not np.array_equal(next(iter(other)).adc, frames[0].adc)


def test_track_reads_the_capture_without_radar_height(capture, tmp_path):
    out = tmp_path / "levels.csv"
    assert main(["track", "--source", "replay", "--adc", str(capture), "--output", str(out), "-q"]) == 0
    rows = list(csv.DictReader(open(out)))
    assert len(rows) == FRAMES


def test_unknown_scenario_is_a_clean_error(tmp_path, capsys):
    rc = main(["simulate", "--scenario", "no-such-scenario-v9", "--frames", "1", "--out", str(tmp_path / "x")])
    assert rc == 2
    assert "no-such-scenario-v9" in capsys.readouterr().err
