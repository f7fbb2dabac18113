"""Tracking metrics against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchmarks.metrics import lock_loss_episodes, tracking_metrics


def test_hand_computed_example() -> None:
    t = np.arange(7) * 0.5  # 2 Hz
    truth = np.full(7, 4.0)
    est = np.array([4.1, 3.8, 7.0, 0.5, 4.0, np.nan, 4.3])
    lat = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0])
    pouring = np.array([0, 0, 1, 1, 1, 0, 0], bool)
    m = tracking_metrics(truth, est, t, lat, pouring, lock_threshold_cm=2.0)
    # valid errors: 0.1, 0.2, 3.0, 3.5, 0.0, 0.3 -> sorted 0, .1, .2, .3, 3, 3.5
    assert m["median_err_cm"] == pytest.approx(0.25)
    assert m["max_err_cm"] == pytest.approx(3.5)
    assert m["p95_err_cm"] == pytest.approx(3.0 + 0.75 * 0.5)  # linear interpolation at rank 4.75
    assert m["median_err_pouring_cm"] == pytest.approx(3.0)  # 3.0, 3.5, 0.0
    assert m["invalid_frac"] == pytest.approx(1 / 7)
    # lost: frames 2, 3 (error > 2) and 5 (no estimate)
    assert m["lock_loss_frac"] == pytest.approx(3 / 7)
    assert m["n_lock_losses"] == 2
    # episode 1: frames 2-3, back in lock at frame 4: 2.0 - 1.0 = 1.0 s; episode 2: frame 5 -> 6: 0.5 s
    assert m["reacquire_max_s"] == pytest.approx(1.0)
    assert m["reacquire_mean_s"] == pytest.approx(0.75)
    assert m["lost_at_end"] == 0.0
    assert m["latency_median_ms"] == pytest.approx(4.0)
    assert m["n_frames"] == 7


def test_episode_at_start_and_end() -> None:
    t = np.arange(6) * 0.02
    d, at_end = lock_loss_episodes(np.array([1, 0, 0, 0, 1, 1], bool), t)
    assert at_end
    assert d == pytest.approx([0.02, 0.04])  # [t1 - t0, t5 - t4 + dt] = [0.02, 0.10 - 0.08 + 0.02]
    assert lock_loss_episodes(np.zeros(4, bool), t[:4]) == ([], False)


def test_perfect_and_empty_tracks() -> None:
    t = np.arange(10) / 50
    truth = np.linspace(0, 5, 10)
    m = tracking_metrics(truth, truth.copy(), t)
    assert m["median_err_cm"] == 0 and m["lock_loss_frac"] == 0 and m["reacquire_max_s"] == 0
    assert math.isnan(m["latency_median_ms"])
    m = tracking_metrics(truth, np.full(10, np.nan), t)
    assert math.isnan(m["median_err_cm"]) and m["lock_loss_frac"] == 1.0 and m["lost_at_end"] == 1.0
    assert m["reacquire_max_s"] == pytest.approx(10 / 50)
    with pytest.raises(ValueError, match="equal 1-D shapes"):
        tracking_metrics(truth, truth[:-1], t)
