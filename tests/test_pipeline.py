"""Pipeline: raw frame -> level with every registered tracker; lost-bytes frames skipped, never estimated."""

from __future__ import annotations

import math

import numpy as np
import pytest

from radareye.config import default_config
from radareye.constants import C_M_PER_S
from radareye.dsp.types import MountGeometry
from radareye.frame import RadarFrame
from radareye.pipeline import Pipeline
from radareye.track.base import TRACKERS, make_tracker, tracker_names

CFG = default_config()
GEO = MountGeometry(radar_height_m=0.30, container_radius_m=0.04, container_height_m=0.10)


def _frame(index: int, level_m: float, rng: np.random.Generator, lost: int = 0) -> RadarFrame:
    r = GEO.radar_height_m - level_m
    x = 200.0 * np.exp(2j * np.pi * CFG.freqs_hz * 2 * r / C_M_PER_S)  # device convention, boresight echo
    noise = rng.standard_normal(CFG.frame_shape) + 1j * rng.standard_normal(CFG.frame_shape)
    adc = (np.broadcast_to(x, CFG.frame_shape) + 4.0 * noise).astype(np.complex64)
    return RadarFrame(index, index * CFG.frame_period_s, adc, lost_bytes=lost)


def test_registry_lists_the_required_trackers() -> None:
    assert {"physics", "peak", "smooth", "kalman"} <= set(tracker_names())
    for name, spec in TRACKERS.items():
        assert ":" in spec.target and spec.help, name


@pytest.mark.parametrize("name", [n for n in TRACKERS if n != "learned"])
def test_every_tracker_measures_a_static_level(name: str) -> None:
    rng = np.random.default_rng(1)
    pipe = Pipeline(CFG, GEO, name)
    ests = [pipe.process(_frame(k, 0.045, rng)) for k in range(20)]
    levels = np.array([e.level_cm for e in ests])
    tol = 0.1 if name != "physics-paper" else CFG.range_resolution_m * 100 / 2  # the paper's has no refinement
    assert np.all(np.abs(levels[-5:] - 4.5) < tol), (name, levels[-5:])
    assert all(0.0 <= e.confidence <= 1.0 for e in ests)
    assert all(0 <= e.bin[1] < pipe.grid.shape[1] for e in ests)


def test_lost_bytes_frame_is_skipped_not_estimated() -> None:
    rng = np.random.default_rng(2)
    pipe = Pipeline(CFG, GEO, "physics")
    frames = [_frame(k, 0.03, rng, lost=(1024 if k == 15 else 0)) for k in range(20)]
    ests = [pipe.process(f) for f in frames]
    assert math.isnan(ests[15].level_cm) and ests[15].bin == (-1, -1)
    assert pipe.frames_skipped == 1
    assert all(e.valid for k, e in enumerate(ests) if k != 15)
    # the tracker never saw the lost frame: one update fewer
    assert pipe.tracker.path().shape == (19, 2)


def test_pipeline_accepts_a_built_tracker_and_checks_its_grid() -> None:
    pipe = Pipeline(CFG, GEO, "peak")
    tr = make_tracker("kalman", pipe.grid, GEO)
    assert Pipeline(CFG, GEO, tr, grid=pipe.grid).tracker is tr
    from radareye.dsp.beamform import make_grid

    small = make_grid((-0.1, 0.1), (0.2, 0.3), 4, 8)
    with pytest.raises(ValueError, match="grid"):
        Pipeline(CFG, GEO, make_tracker("peak", small, GEO))


def test_pipeline_with_adaptive_clutter_runs_and_tracks() -> None:
    rng = np.random.default_rng(3)
    pipe = Pipeline(CFG, GEO, "physics", clutter="adaptive")
    ests = [pipe.process(_frame(k, 0.03 + 1e-4 * k, rng)) for k in range(30)]
    assert pipe.last_spectrum is not None and pipe.last_spectrum.power.shape == pipe.grid.shape
    assert abs(ests[-1].level_cm - (3.0 + 0.01 * 29)) < 0.2


def test_all_zero_frame_gives_no_estimate_even_after_a_clutter_filter() -> None:
    """A dead frame minus a learnt background would be the negated background: it must give NaN instead."""
    rng = np.random.default_rng(4)
    pipe = Pipeline(CFG, GEO, "peak", clutter="adaptive")
    for k in range(10):
        assert pipe.process(_frame(k, 0.03, rng)).valid
    dead = RadarFrame(10, 0.2, np.zeros(CFG.frame_shape, np.complex64))
    assert not pipe.process(dead).valid
    assert pipe.process(_frame(11, 0.03, rng)).valid


@pytest.mark.parametrize("measure", ["auto", "none"])
def test_a_frame_with_a_nan_sample_is_skipped_like_a_lost_one(measure: str) -> None:
    """A NaN (or inf) sample: no estimate for that frame, no error, and the frames after it estimated as if it
    had never come (the model-based stage and the adaptive clutter filter never see it)."""
    rng = np.random.default_rng(5)
    frames = [_frame(k, 0.03 + 2e-4 * k, rng) for k in range(25)]
    bad = [frames[12].adc.copy(), frames[13].adc.copy()]
    bad[0][0, 1, 7] = np.nan
    bad[1][2, 0, 3] = np.inf
    clutter = "adaptive" if measure == "none" else "auto"
    pipe = Pipeline(CFG, GEO, "physics", measure=measure, clutter=clutter)
    ref = Pipeline(CFG, GEO, "physics", measure=measure, clutter=clutter)
    got, want = [], []
    for k, f in enumerate(frames):
        if k in (12, 13):
            est = pipe.process(RadarFrame(f.index, f.time_s, bad[k - 12]))
            assert not est.valid and math.isnan(est.level_cm)
            continue
        got.append(pipe.process(f).level_cm)
        want.append(ref.process(f).level_cm)
    assert pipe.frames_skipped == 2
    np.testing.assert_array_equal(got, want)
    assert np.all(np.isfinite(got))
