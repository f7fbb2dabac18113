"""Every registered measurement stage on closed-form signals; the registry and the tracker adapter."""

from __future__ import annotations

import math

import numpy as np
import pytest

from radareye.config import default_config
from radareye.dsp.beamform import Beamformer, make_grid
from radareye.dsp.types import Spectrum
from radareye.measure import (
    STAGES,
    Candidate,
    MeasureError,
    make_stage,
    stage_names,
    surface_candidate,
    surface_range_m,
)
from tests.signals import add_noise, echo_sum

C = 299_792_458.0
CFG = default_config()
BIN_M = CFG.range_resolution_m
GRID = make_grid((-0.4, 0.4), (0.20, 0.42), 16, 64)
BF = Beamformer(CFG, GRID)


def frame(echoes: list[tuple[float, complex, float]], snr_db: float, rng: np.random.Generator, index: int = 0):
    """Closed-form frame: r[m, k] = sum A exp(j 2 pi f_k (2 R - m d sin(phi)) / c) + white noise, the noise
    set for an integrated SNR of ``snr_db`` relative to a unit echo; spectrum from the dsp beamformer."""
    sigma = math.sqrt(CFG.num_rx * CFG.num_samples / 10 ** (snr_db / 10))
    r = add_noise(echo_sum(CFG, echoes), sigma, rng).astype(np.complex64)
    return Spectrum(power=BF.power(r), grid=GRID, r=r, frame_index=index)


def test_registry_lists_the_stages() -> None:
    names = stage_names()
    for n in ("peak", "zoom", "ml", "phase", "esprit", "esprit-free"):
        assert n in names
    assert set(names) == set(STAGES)
    with pytest.raises(KeyError, match="unknown measurement stage"):
        make_stage("nope", CFG, GRID)


@pytest.mark.parametrize("name", stage_names())
def test_every_stage_finds_a_single_echo(name: str) -> None:
    """One echo at 30 dB, off-grid, seen from 0.15 rad: every stage within 2 mm over 10 frames (median)."""
    stage = make_stage(name, CFG, GRID)
    assert stage.name == name
    rng = np.random.default_rng(1)
    r_s = 0.3137
    stage.learn_static([frame([(r_s, 1.0, 0.15)], 30, rng, i) for i in range(4)], surface_range_m=r_s)
    errs = []
    for i in range(10):
        cands = stage.measure(frame([(r_s, 1.0, 0.15)], 30, rng, i), r_s + 0.002)
        assert cands and all(isinstance(c, Candidate) for c in cands)
        best = surface_candidate(cands, r_s + 0.002)
        assert best is not None and best.label == "surface"
        errs.append(abs(best.range_m - r_s))
    assert np.median(errs) < 2e-3


def test_zoom_and_ml_refine_beyond_the_grid() -> None:
    """Single echo at 40 dB: zoom / ML errors well below the grid's 3.5 mm range step; ML near the bound."""
    rng = np.random.default_rng(2)
    stages = {n: make_stage(n, CFG, GRID) for n in ("peak", "zoom", "ml")}
    errs: dict[str, list[float]] = {n: [] for n in stages}
    for _ in range(40):
        r_s = 0.30 + rng.uniform(-0.5, 0.5) * BIN_M
        spec = frame([(r_s, np.exp(2j * np.pi * rng.uniform()), 0.0)], 40, rng)
        for n, st in stages.items():
            errs[n].append(st.measure(spec, r_s)[0].range_m - r_s)
    bound = C / (4 * math.pi * CFG.sampled_bandwidth_hz) * math.sqrt(6 / 10**4)
    assert np.std(errs["ml"]) < 1.5 * bound
    assert np.std(errs["zoom"]) < 3 * bound


def test_phase_stage_follows_a_slow_surface_below_the_frequency_bound() -> None:
    """A surface rising 0.1 mm per frame at 20 dB: the phase stage's error (after settling) beats the
    per-frame ML error, which is at the frequency-only bound."""
    rng = np.random.default_rng(3)
    phase, ml = make_stage("phase", CFG, GRID), make_stage("ml", CFG, GRID)
    e_phase, e_ml = [], []
    for i in range(60):
        r_s = 0.32 - 1e-4 * i
        spec = frame([(r_s, 1.0, 0.0)], 20, rng, i)
        p = phase.measure(spec, r_s)[0].range_m
        q = ml.measure(spec, r_s)[0].range_m
        if i >= 20:
            e_phase.append(p - r_s)
            e_ml.append(q - r_s)
    assert np.sqrt(np.mean(np.square(e_phase))) < 0.7 * np.sqrt(np.mean(np.square(e_ml)))
    phase.reset()
    assert phase.measure(frame([(0.3, 1.0, 0.0)], 30, rng), 0.3)


def test_surface_adapter() -> None:
    c = [
        Candidate(0.30, 0.0, 1.0, label="clutter"),
        Candidate(0.31, 0.0, 0.5),
        Candidate(0.35, 0.0, 2.0),
    ]
    assert surface_candidate(c, 0.305).range_m == 0.31
    assert surface_candidate(c, None).range_m == 0.35  # strongest non-clutter
    assert surface_candidate(c, 0.2, max_distance_m=0.05) is None
    assert surface_candidate([c[0]], 0.3) is None
    stage = make_stage("ml", CFG, GRID)
    spec = frame([(0.33, 1.0, 0.0)], 40, np.random.default_rng(0))
    assert abs(surface_range_m(stage, spec, 0.33) - 0.33) < 1e-3
    assert math.isnan(surface_range_m(stage, spec, 0.33, max_distance_m=-1.0))


def test_peak_stages_need_a_grid_and_matching_spectra() -> None:
    with pytest.raises(MeasureError, match="grid"):
        make_stage("peak", CFG)
    stage = make_stage("peak", CFG, GRID)
    bad = Spectrum(power=np.zeros((3, 3), np.float32), grid=GRID, r=np.zeros((4, 256), np.complex64))
    with pytest.raises(MeasureError, match="shape"):
        stage.measure(bad)


def test_candidates_feed_the_physics_tracker_through_a_static_echo() -> None:
    """Integration: esprit candidates -> PhysicsTracker.update_candidates while the surface rises through
    the range of a static echo of about equal strength (0.8 mm per frame, 30 dB; the pre-pour surface one
    bin from the static echo): the level stays within 1 mm (median) and 5 mm (worst) of the truth."""
    from radareye.dsp.beamform import default_grid
    from radareye.dsp.types import MountGeometry
    from radareye.measure import candidates_to_arrays
    from radareye.track.base import make_tracker

    geo = MountGeometry(radar_height_m=0.34, container_radius_m=0.04, container_height_m=0.12)
    grid = default_grid(CFG, geo)
    bf = Beamformer(CFG, grid)
    stage = make_stage("esprit", CFG, grid, geo)
    tracker = make_tracker("physics", grid, geo, max_flow_ml_per_s=400.0)
    tracker.reset(None)
    rng = np.random.default_rng(7)
    r_c, r0 = 0.300, 0.340

    def spec(r_s: float, i: int) -> Spectrum:
        s = frame([(r_s, 1.0, 0.0), (r_c, 0.9j, 0.05)], 30, rng, i)
        return Spectrum(power=bf.power(s.r), grid=grid, r=s.r, frame_index=i, time_s=0.02 * i)

    pre = [spec(r0, i) for i in range(12)]
    stage.learn_static(pre, surface_range_m=r0)
    prior, errs = r0, []
    for i in range(60):
        r_s = r0 - 8e-4 * max(i - 12, 0)
        sp = spec(r_s, i)
        ranges, angles, amps = candidates_to_arrays(stage.measure(sp, prior))
        est = tracker.update_candidates(ranges, angles, amps, sp.time_s)
        if est.valid:
            prior = est.range_m
            if i >= 12:
                errs.append(abs(est.range_m - r_s))
    assert len(errs) == 48
    assert np.median(errs) < 1e-3
    assert np.max(errs) < 5e-3


def test_measured_tracker_runs_in_the_pipeline() -> None:
    """MeasuredTracker (esprit -> physics) as the Pipeline's tracker: raw frames in, levels out, both
    pipelines started from the pre-pour level; through a static echo of about equal strength it stays within
    1 mm (median) of the truth, and beats the spectrum-only physics tracker (with its own sub-bin
    refinement) on the same frames."""
    from radareye.dsp.beamform import default_grid
    from radareye.dsp.types import MountGeometry
    from radareye.frame import RadarFrame
    from radareye.measure.driver import MeasuredTracker
    from radareye.pipeline import Pipeline
    from radareye.track.base import make_tracker

    geo = MountGeometry(radar_height_m=0.34, container_radius_m=0.04, container_height_m=0.12)
    grid = default_grid(CFG, geo)
    rng = np.random.default_rng(9)
    r_c, r0 = 0.300, 0.340
    truth, frames = [], []
    for i in range(60):
        r_s = r0 - 8e-4 * max(i - 12, 0)
        s = frame([(r_s, 1.0, 0.0), (r_c, 0.9j, 0.05)], 30, rng, i)
        adc = np.repeat(s.r[None], CFG.chirps_per_frame, axis=0)  # identical chirps: r is their mean
        frames.append(RadarFrame(index=i, time_s=0.02 * i, adc=adc))
        truth.append(r_s)
    opts = {"max_flow_ml_per_s": 400.0}
    measured = MeasuredTracker(make_stage("esprit", CFG, grid, geo), make_tracker("physics", grid, geo, **opts))
    pipes = {
        "measured": Pipeline(CFG, geo, tracker=measured, grid=grid, clutter=None),
        "spectrum": Pipeline(
            CFG, geo, tracker="physics", grid=grid, tracker_options=opts, clutter=None, measure="none"
        ),
    }
    from radareye.estimate import LevelEstimate

    start = LevelEstimate(level_cm=(geo.radar_height_m - r0) * 100.0, range_m=r0)  # the pre-pour level
    errs = {}
    for name, pipe in pipes.items():
        pipe.reset(start)
        est = [pipe.process(f) for f in frames]
        errs[name] = np.array([abs(e.range_m - t) for e, t in zip(est[12:], truth[12:], strict=True)])
    assert np.all(np.isfinite(errs["measured"]))
    assert np.median(errs["measured"]) < 1e-3
    assert np.median(errs["measured"]) < 0.5 * np.median(errs["spectrum"])
