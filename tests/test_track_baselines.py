"""Baselines: peak (argmax), smooth (top-5 peaks over 5 frames), kalman (constant velocity + gating),
checked on hand-built spectra whose expected answers follow from the definitions."""

from __future__ import annotations

import numpy as np
import pytest

from radareye.dsp.types import AoaTofGrid, MountGeometry, Spectrum
from radareye.estimate import LevelEstimate
from radareye.track.base import level_cm_from_range, make_tracker
from radareye.track.peak import local_maxima

GEO = MountGeometry(radar_height_m=0.30, container_radius_m=0.04)
GRID = AoaTofGrid(np.linspace(-0.2, 0.2, 5), np.linspace(0.20, 0.30, 101))  # 1 mm range step


def _spec(peaks: list[tuple[int, int, float]], t: int = 0, width: float = 3.0) -> Spectrum:
    """Gaussian bumps (angle index, range index, height) on a low floor: exact local maxima at the centres."""
    j = np.arange(GRID.shape[1])
    p = np.full(GRID.shape, 0.01)
    for i, jc, h in peaks:
        p[i] = np.maximum(p[i], h * np.exp(-0.5 * ((j - jc) / width) ** 2))
    return Spectrum(p.astype(np.float32), GRID, None, t, 0.02 * t)


def _level(j: float) -> float:
    return level_cm_from_range(0.20 + 0.001 * j, GEO)


def test_local_maxima_sorted_by_height() -> None:
    v = np.array([0.0, 2.0, 1.0, 5.0, 4.0, 4.5, 3.0])
    assert local_maxima(v).tolist() == [3, 5, 1]


def test_peak_is_the_argmax_and_refined_on_the_grid() -> None:
    tr = make_tracker("peak", GRID, GEO)
    est = tr.update(_spec([(1, 30, 1.0), (3, 70, 2.0)]))
    assert est.bin == (3, 70)
    assert est.level_cm == pytest.approx(_level(70), abs=1e-4)  # symmetric bump: the parabola stays at 70
    assert est.confidence == pytest.approx(1.0 - 0.01 / 2.0, abs=0.02)  # no second peak on angle row 3
    est = tr.update(_spec([(1, 30, 1.0), (3, 70, 0.5)]))
    assert est.bin == (1, 30)  # no memory: the stronger echo wins
    assert tr.path().tolist() == [[3, 70], [1, 30]]


def test_peak_parabolic_refinement_between_cells() -> None:
    j = np.arange(GRID.shape[1])
    p = np.tile(np.exp(-0.5 * ((j - 40.3) / 4.0) ** 2), (5, 1))  # a bump centred 0.3 cell past 40
    est = make_tracker("peak", GRID, GEO).update(Spectrum(p, GRID, None))
    # a 3-point parabola through a Gaussian's log would be exact; through the Gaussian itself it is within 0.05 cell
    assert est.range_m == pytest.approx(0.2403, abs=0.05e-3)


def test_smooth_averages_the_top5_peaks_of_the_last_5_frames() -> None:
    tr = make_tracker("smooth", GRID, GEO)
    centres = [50, 52, 54, 56, 58, 60]
    ests = [tr.update(_spec([(2, c, 1.0), (2, 10, 0.3)], t)) for t, c in enumerate(centres)]
    # frame t averages the surface peaks of frames max(0, t-4)..t (the weaker peak at 10 never makes the top 5)
    for t, est in enumerate(ests):
        window = centres[max(0, t - 4) : t + 1]
        assert est.level_cm == pytest.approx(_level(float(np.mean(window))), abs=1e-3), t
    # a strong interferer in one frame pulls the average by one fifth of its offset
    tr.reset()
    for t in range(5):
        tr.update(_spec([(2, 50, 1.0)], t))
    est = tr.update(_spec([(2, 50, 0.5), (2, 90, 1.0)], 5))
    top5 = sorted([50, 50, 50, 50, 90])  # heights relative to each frame's max: 1,1,1,1 and 1 (the 90)
    assert est.level_cm == pytest.approx(_level(float(np.mean(top5))), abs=1e-3)


def test_kalman_gates_an_outlier_and_reinitializes_after_misses() -> None:
    tr = make_tracker("kalman", GRID, GEO, max_misses=3)
    for t in range(10):
        tr.update(_spec([(2, 50, 1.0)], t))
    est = tr.update(_spec([(2, 90, 1.0)], 10))  # 4 cm jump in one frame: far outside the 3-sigma gate
    assert est.level_cm == pytest.approx(_level(50), abs=0.02)
    for t in range(11, 13):
        est = tr.update(_spec([(2, 90, 1.0)], t))
    assert est.level_cm == pytest.approx(_level(90), abs=0.02)  # third miss: re-initialized on the measurement


def test_kalman_follows_a_constant_velocity_ramp_without_lag() -> None:
    tr = make_tracker("kalman", GRID, GEO)
    for t in range(60):
        est = tr.update(_spec([(2, 20 + t, 1.0)], t))  # 1 mm per frame = 5 cm/s
    # a constant-velocity filter has no steady-state lag on a ramp
    assert est.level_cm == pytest.approx(_level(79), abs=0.02)


@pytest.mark.parametrize("name", ["peak", "smooth", "kalman", "physics"])
def test_zero_spectrum_gives_no_estimate(name: str) -> None:
    tr = make_tracker(name, GRID, GEO)
    tr.reset(LevelEstimate(5.0))
    est = tr.update(Spectrum(np.zeros(GRID.shape, np.float32), GRID, None))
    assert not est.valid and est.bin == (-1, -1)
    assert not tr.update(Spectrum(np.full(GRID.shape, np.nan, np.float32), GRID, None)).valid


def test_wrong_grid_shape_is_rejected() -> None:
    tr = make_tracker("peak", GRID, GEO)
    with pytest.raises(ValueError, match="grid"):
        tr.update(Spectrum(np.ones((2, 2), np.float32), GRID, None))


def test_unknown_tracker_lists_the_known() -> None:
    with pytest.raises(KeyError, match="physics"):
        make_tracker("nosuch", GRID, GEO)


def test_range_filter_with_reset_averages_jitter_without_lag_and_follows_a_jump_at_once() -> None:
    """RangeFilter(reset_m): on a 2 cm/s ramp with 2 mm white jitter at 50 Hz the filtered range's error is less
    than half the raw one's and unbiased (no lag on a steady ramp); a 3 cm jump re-initializes it on the jump's
    measurement itself, where the chi-square gate of the default mode holds the prediction instead."""
    from radareye.track.kalman import RangeFilter

    rng = np.random.default_rng(11)
    t = np.arange(400) * 0.02
    truth = 0.25 - 0.02 * t
    z = truth + rng.normal(0.0, 0.002, t.size)
    f = RangeFilter(meas_std_m=0.002, accel_std_m_per_s2=0.12, reset_m=0.015)
    out = np.array([f.update(float(zi), float(ti))[0] for zi, ti in zip(z, t, strict=True)])
    err, raw = (out - truth)[50:], (z - truth)[50:]
    assert np.sqrt(np.mean(err**2)) < 0.5 * np.sqrt(np.mean(raw**2))
    assert abs(np.mean(err)) < 3e-4
    jumped, passed = f.update(float(truth[-1] - 0.03), float(t[-1] + 0.02))
    assert jumped == truth[-1] - 0.03 and not passed
    g = RangeFilter(meas_std_m=0.002, accel_std_m_per_s2=0.12)
    for zi, ti in zip(z, t, strict=True):
        g.update(float(zi), float(ti))
    held, passed = g.update(float(truth[-1] - 0.03), float(t[-1] + 0.02))
    assert not passed and abs(held - (truth[-1] - 0.0004)) < 0.005
