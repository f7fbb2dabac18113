"""MeasuredTracker (radareye.measure.driver) in the default pipeline: the static start, the physical range
limits, coasting, and the tracker's association gate, on closed-form raw frames."""

from __future__ import annotations

import math

import numpy as np
import pytest

from radareye.config import default_config
from radareye.dsp.types import MountGeometry
from radareye.frame import RadarFrame
from radareye.pipeline import Pipeline
from tests.signals import add_noise, echo_sum

C = 299_792_458.0
CFG = default_config()
H_M = 0.30
GEO = MountGeometry(radar_height_m=H_M, container_radius_m=0.04, container_height_m=0.10)
RIM_M = math.hypot(H_M - 0.10, 0.04)


def raw_frame(echoes: list[tuple[float, complex, float]], sigma: float, rng: np.random.Generator, index: int):
    """A raw ADC frame [chirps, rx, samples]: sum A exp(j 2 pi f_k (2 R - m d sin(phi)) / c) on every chirp,
    plus complex white noise of std ``sigma`` per sample (ADC counts)."""
    adc = add_noise(np.repeat(echo_sum(CFG, echoes)[None], CFG.chirps_per_frame, axis=0), sigma, rng)
    return RadarFrame(index=index, time_s=index * CFG.frame_period_s, adc=adc.astype(np.complex64))


def test_default_physics_pipeline_has_the_esprit_stage() -> None:
    assert Pipeline(CFG, GEO).measure == "esprit"
    assert Pipeline(CFG, GEO, measure="none").measure is None
    assert Pipeline(CFG, GEO, tracker="kalman").measure is None  # baselines stay on the spectrum
    assert Pipeline(CFG, GEO).clutter is None  # the stage models static clutter itself
    assert Pipeline(CFG, GEO, measure="none").clutter is not None
    from radareye.dsp.beamform import default_grid
    from radareye.measure import make_stage
    from radareye.measure.driver import MeasuredTracker
    from radareye.track.base import make_tracker

    grid = default_grid(CFG, GEO)
    built = MeasuredTracker(make_stage("esprit", CFG, grid, GEO), make_tracker("physics", grid, GEO))
    assert Pipeline(CFG, GEO, tracker=built, grid=grid).clutter is None  # a stage given built: no filter either


def test_empty_container_start_is_the_bottom_not_the_stronger_rim_or_the_table() -> None:
    """Empty container: the rim echo is 1.5x the bottom's and a table echo lies 1.2 cm beyond the bottom. From
    the first frame on the level is the bottom's (|level| < 1 mm), never the rim's (~9.6 cm) or below zero."""
    rng = np.random.default_rng(3)
    echoes = [(RIM_M, 1500.0, 0.0), (H_M, 1000.0j, 0.0), (H_M + 0.012, 700.0, 0.0)]
    pipe = Pipeline(CFG, GEO)
    levels = np.array([pipe.process(raw_frame(echoes, 20.0, rng, i)).level_cm for i in range(40)])
    assert np.all(np.isfinite(levels))
    assert np.abs(levels).max() < 0.1, levels


def test_a_stage_echo_beyond_the_bottom_is_never_the_surface() -> None:
    """Oil-like: the bottom seen through the liquid at (H - L) + sqrt(eps) L, stronger than the surface. The level
    follows the surface (within 1 mm) as it rises, not the apparent bottom beyond the radar height."""
    rng = np.random.default_rng(4)
    pipe = Pipeline(CFG, GEO)
    errs = []
    for i in range(120):
        level_m = 0.02 + 2e-4 * max(i - 20, 0)
        r_s = H_M - level_m
        r_b = r_s + math.sqrt(2.5) * level_m  # beyond H for any level > 0
        est = pipe.process(raw_frame([(r_s, 600.0, 0.0), (r_b, 900.0j, 0.0), (RIM_M, 300.0, 0.0)], 20.0, rng, i))
        errs.append(abs(est.level_cm - level_m * 100.0))
    assert np.median(errs) < 0.1 and max(errs) < 0.5, (np.median(errs), max(errs))


def test_frames_without_any_echo_coast_then_give_nan() -> None:
    """After a lock, frames holding no echo at all repeat the last level at zero confidence for ``coast_frames``
    frames, then give no estimate (NaN), never a made-up level."""
    rng = np.random.default_rng(5)
    pipe = Pipeline(CFG, GEO, driver_options={"coast_frames": 10})
    echoes = [(H_M - 0.03, 1000.0, 0.0)]
    last = None
    for i in range(30):
        last = pipe.process(raw_frame(echoes, 20.0, rng, i))
    assert abs(last.level_cm - 3.0) < 0.05
    coast = pipe.tracker.coast_frames
    # a frame of pure noise is no echo for the stage; an all-zero frame would be skipped by the Pipeline
    out = [pipe.process(raw_frame([], 1e-3, rng, 30 + k)) for k in range(coast + 3)]
    held = [e for e in out if e.valid]
    assert 0 < len(held) <= coast
    assert all(e.level_cm == last.level_cm and e.confidence == 0.0 for e in held)
    assert not out[-1].valid


def test_a_far_candidate_does_not_make_the_level_jump() -> None:
    """Static surface at 5 cm; for one frame the surface's echo vanishes and another echo appears 1.5 cm away
    (inside one range bin, so inside the tracked cell's ridge). The level moves by less than the 6 mm gate
    allows (the path's step), not to the other echo."""
    from radareye.dsp.beamform import default_grid
    from radareye.track.base import make_tracker

    grid = default_grid(CFG, GEO)
    tr = make_tracker("physics", grid, GEO)
    r_s = H_M - 0.05
    for i in range(40):
        est = tr.update_candidates(np.array([r_s]), np.array([0.0]), np.array([1.0]), i * 0.02)
    assert abs(est.range_m - r_s) < 1e-9
    jump = tr.update_candidates(np.array([r_s - 0.015]), np.array([0.0]), np.array([1.0]), 40 * 0.02)
    assert abs(jump.range_m - r_s) < 0.006, jump.range_m - r_s
    back = tr.update_candidates(np.array([r_s]), np.array([0.0]), np.array([1.0]), 41 * 0.02)
    assert abs(back.range_m - r_s) < 1e-9
    # the earlier behaviour (gate = the ridge's half-width) takes the far echo
    tr2 = make_tracker("physics", grid, GEO)
    for i in range(40):
        tr2.update_candidates(np.array([r_s]), np.array([0.0]), np.array([1.0]), i * 0.02, gate_m=None)
    far = tr2.update_candidates(np.array([r_s - 0.015]), np.array([0.0]), np.array([1.0]), 0.8, gate_m=None)
    assert abs(far.range_m - (r_s - 0.015)) < 1e-9


def test_level_filter_averages_the_frame_to_frame_jitter_of_the_surface_echo() -> None:
    """A static surface at 4 cm whose echo is pulled by up to +-2.5 mm from frame to frame (as the stream and ripple
    do): the default pipeline reports the level with less than half the jitter of the chosen echo's own range
    (``driver_options={"level_filter": False}``), and the same median."""
    rng_j = np.random.default_rng(12)
    pulls = rng_j.uniform(-0.0025, 0.0025, 150)
    out = {}
    for name, opts in (("filtered", None), ("raw", {"level_filter": False})):
        rng = np.random.default_rng(13)
        pipe = Pipeline(CFG, GEO, driver_options=opts)
        lv = [
            pipe.process(raw_frame([(H_M - 0.04 + p, 1000.0, 0.0)], 20.0, rng, i)).level_cm for i, p in enumerate(pulls)
        ]
        out[name] = np.array(lv[30:]) - 4.0
    assert np.std(out["filtered"]) < 0.5 * np.std(out["raw"]), (np.std(out["filtered"]), np.std(out["raw"]))
    assert abs(np.median(out["filtered"]) - np.median(out["raw"])) < 0.03


def _empty_container_echoes(ring_rel: float = -0.97) -> list[tuple[float, complex, float]]:
    """An empty container's bottom as physical optics gives it (its specular point at H and, ring_rel times that,
    its edge ring at sqrt(H^2 + a^2), 2.7 mm behind), the table seen through the bottom 1.2 cm beyond and the
    rim, stronger than the bottom (near the Fresnel-zone null the bottom's mirror and ring almost cancel)."""
    a = GEO.container_radius_m
    return [
        (H_M, 1000.0j, 0.0),
        (math.hypot(H_M, a), 1000.0j * ring_rel, 0.0),
        (H_M + 0.012, 400.0, 0.0),
        (RIM_M, 1500.0, 0.0),
    ]


def test_empty_container_bottom_with_its_edge_ring_is_found_at_the_radar_height() -> None:
    """The bottom's mirror-and-ring pair plus the table: free echoes split the cluster (a level 2-3 mm off
    throughout without the bottom hypothesis, ``bottom_bins=0``); with it (default) the level is the bottom's
    within 1 mm once the static model is learned (10 frames; the fit of the first frames' mean is not yet poor
    enough to try it, and they start 2.5 mm off)."""
    levels = {}
    for name, opts in (("default", None), ("free", {"bottom_bins": 0.0})):
        rng = np.random.default_rng(14)
        pipe = Pipeline(CFG, GEO, measure_options=opts)
        frames = [raw_frame(_empty_container_echoes(), 10.0, rng, i) for i in range(40)]
        levels[name] = np.array([pipe.process(f).level_cm for f in frames])
    assert np.median(np.abs(levels["free"][10:])) > 0.15, levels["free"]  # the scene is a real test
    assert np.abs(levels["default"][10:]).max() < 0.1, levels["default"]
    assert np.median(np.abs(levels["default"][10:])) < 0.03


def _shallow_fill(level_m: float, ring: float, sigma: float = 10.0, measure_options: dict | None = None) -> np.ndarray:
    """Levels [cm] of 40 frames of a static fill ``level_m`` deep: the surface echo and its edge ring (``ring``
    times it, sqrt(R^2 + a^2) behind), the rim, the table beyond the bottom (water hides the bottom)."""
    r_s = H_M - level_m
    echoes = [
        (r_s, 1000.0, 0.0),
        (math.hypot(r_s, GEO.container_radius_m), 1000.0 * ring, 0.0),
        (RIM_M, 1500.0, 0.0),
        (H_M + 0.012, 100.0, 0.0),
    ]
    rng = np.random.default_rng(15)
    pipe = Pipeline(CFG, GEO, measure_options=measure_options)
    return np.array([pipe.process(raw_frame(echoes, sigma, rng, i)).level_cm for i in range(40)])


@pytest.mark.parametrize("level_m", [0.015, 0.03])
def test_bottom_hypothesis_does_not_take_a_shallow_fill(level_m: float) -> None:
    """A static fill 1.5 or 3 cm deep with a ring of 0.3 of the surface's echo: the level is the surface's within
    1 mm from the first frames on, never the radar height's."""
    lv = _shallow_fill(level_m, -0.3)
    assert np.all(np.isfinite(lv))
    assert np.abs(lv - 100.0 * level_m).max() < 0.1, lv


def test_full_strength_surface_ring_is_resolved_with_a_finer_static_separation() -> None:
    """The ring as physical optics gives it for isotropic antennas (-0.97 of the surface's echo, 2.8 mm behind) on
    a 1.5 cm fill: with ``static_min_sep_bins=0.04`` the static fit resolves the pair and the level is the
    surface's within 1 mm once the model is learned (10 frames)."""
    lv = _shallow_fill(0.015, -0.97, measure_options={"static_min_sep_bins": 0.04})
    assert np.abs(lv[10:] - 1.5).max() < 0.1, lv


@pytest.mark.xfail(strict=True, reason="known: the default static separation (0.08 bin) merges a full-strength ring")
def test_full_strength_surface_ring_with_the_default_static_separation() -> None:
    """Known limitation (see ``EspritStage``'s ``static_min_sep_bins``): merged, the surface and its ring leave a
    model error that a spurious echo near the bottom takes; the start goes there and the level stays near 0.8 cm
    for a 1.5 cm fill."""
    lv = _shallow_fill(0.015, -0.97)
    assert np.abs(lv[10:] - 1.5).max() < 0.1, lv


class _ScriptedTracker:
    """An inner tracker that reports the nearest candidate, except on frame ``jump_at`` where it reports a range
    ``jump_m`` away from every candidate (as a path switching onto another path does); NaN without candidates."""

    name = "scripted"

    def __init__(self, grid, geometry, jump_at: int, jump_m: float) -> None:
        self.grid, self.geometry, self.jump_at, self.jump_m, self.n = grid, geometry, jump_at, jump_m, 0

    def reset(self, initial=None) -> None:
        self.n = 0

    def path(self) -> np.ndarray:
        return np.zeros((0, 2), dtype=int)

    def update_candidates(self, ranges_m, angles_rad, amplitudes, time_s):
        from radareye.estimate import LevelEstimate
        from radareye.track.base import level_cm_from_range

        self.n += 1
        if len(ranges_m) == 0:
            return LevelEstimate.none()
        r = float(ranges_m[int(np.argmax(amplitudes))]) + (self.jump_m if self.n - 1 == self.jump_at else 0.0)
        return LevelEstimate(level_cm_from_range(r, self.geometry), (0, 0), 1.0, r)


def test_coasting_repeats_the_last_supported_estimate_not_a_jump() -> None:
    """Frame 30 reports a level 2.5 cm from every echo (the inner tracker's path carried away); the echo-free
    frames after it repeat the last estimate that had an echo under it (4 cm), not the jump."""
    from radareye.dsp.beamform import default_grid
    from radareye.measure import make_stage
    from radareye.measure.driver import MeasuredTracker

    grid = default_grid(CFG, GEO)
    mt = MeasuredTracker(make_stage("esprit", CFG, grid, GEO), _ScriptedTracker(grid, GEO, 30, -0.025))
    pipe = Pipeline(CFG, GEO, tracker=mt, grid=grid)
    rng = np.random.default_rng(16)
    out = [pipe.process(raw_frame([(H_M - 0.04, 1000.0, 0.0)], 20.0, rng, i)) for i in range(31)]
    assert abs(out[29].level_cm - 4.0) < 0.05 and abs(out[30].level_cm - 4.0) > 1.0  # the jump is reported
    held = [pipe.process(raw_frame([], 20.0, rng, 31 + k)) for k in range(5)]
    assert all(abs(e.level_cm - out[29].level_cm) < 1e-9 and e.confidence == 0.0 for e in held), held


def test_the_empty_bottoms_ring_leaves_the_static_model_once_the_surface_has_risen() -> None:
    """After an empty start (the bottom and its ring learned, the ring as a static echo), liquid at 2 cm hides
    the bottom: once the tracked surface is more than ``ring_hold_m`` above the learned one, the ring is no
    longer in the static model, and the level is the new surface's."""
    from radareye.measure.esprit import EspritStage

    rng = np.random.default_rng(14)  # the frames of test_empty_container_bottom_with_its_edge_ring_...
    pipe = Pipeline(CFG, GEO)
    stage = pipe.tracker.stage
    assert isinstance(stage, EspritStage)
    for i in range(15):
        pipe.process(raw_frame(_empty_container_echoes(), 10.0, rng, i))
    ring_m = math.hypot(H_M, GEO.container_radius_m)
    assert np.abs(stage.static.ranges_m - ring_m).min() < 1e-3  # learned with the bottom
    level = None
    for i in range(15, 140):  # fill 0 -> 2.5 cm at 1 cm/s, the bottom hidden as soon as there is liquid
        depth = min(0.0002 * (i - 15), 0.025)
        echoes = [(RIM_M, 1500.0, 0.0), (H_M + 0.012, 400.0, 0.0), (H_M - depth, 1000.0, 0.0)]
        level = pipe.process(raw_frame(echoes if depth > 0 else _empty_container_echoes(), 10.0, rng, i))
    assert stage.static.size == 0 or np.abs(stage.static.ranges_m - ring_m).min() > 1e-3
    assert abs(level.level_cm - 2.5) < 0.1, level
