"""Sub-bin refinement against closed-form signals and the Cramer-Rao bound (seeded Monte Carlo)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from radareye.config import default_config
from radareye.dsp.refine import (
    PhaseRangeTracker,
    parabolic_peak,
    phase_range_delta_m,
    refine_range,
    refine_range_ml,
    zoom_range_profile,
)

C = 299_792_458.0


@pytest.fixture(scope="module")
def cfg():
    return default_config()


def echo(freqs_hz, range_m, n_rx=4, phases=None, angle_rad=0.0, spacing_m=0.0):
    m = np.arange(n_rx)[:, None]
    ph = np.zeros((n_rx, 1)) if phases is None else np.asarray(phases).reshape(n_rx, 1)
    f = np.asarray(freqs_hz)[None, :]
    return np.exp(1j * ph + 2j * np.pi * f * (2 * range_m / C - m * spacing_m * math.sin(angle_rad) / C))


def test_parabolic_peak_is_exact_on_a_parabola():
    x = np.arange(7.0)
    y = 3.0 - 0.7 * (x - 3.3) ** 2
    frac, height = parabolic_peak(y, 3)
    assert frac == pytest.approx(3.3) and height == pytest.approx(3.0)


def test_zoom_profile_equals_fft_at_bin_ranges(cfg):
    rng = np.random.default_rng(3)
    x = rng.standard_normal(256) + 1j * rng.standard_normal(256)
    bins = np.arange(5, 12)
    ranges = bins * cfg.range_resolution_m
    z = zoom_range_profile(x, cfg.freqs_hz, ranges)[0]
    # Range bin n of the K-point FFT: exp(-j 2 pi f_k 2R/c) = exp(-j 2 pi n k / K) times a phase per n.
    np.testing.assert_allclose(np.abs(z), np.abs(np.fft.fft(x)[bins]), rtol=1e-9)


@pytest.mark.parametrize("method", ["zoom", "ml"])
def test_noiseless_refinement(cfg, method):
    res = cfg.range_resolution_m
    for r_true in (0.2512345, 0.27, 0.2 + 0.49 * res):
        coarse = round(r_true / res) * res
        x = echo(cfg.freqs_hz, r_true, phases=[0.1, 1.0, 2.0, -1.0])
        err = abs(refine_range(x, cfg.freqs_hz, coarse, method=method) - r_true)
        assert err < (1e-9 if method == "ml" else 2e-4)


def test_ml_with_angle_compensation(cfg):
    d = cfg.wavelength_m / 2
    x = echo(cfg.freqs_hz, 0.26, angle_rad=0.5, spacing_m=d)
    r = refine_range_ml(x, cfg.freqs_hz, 0.255, angle_rad=0.5, spacing_m=d)
    assert abs(r - 0.26) < 1e-9


def test_range_error_within_2x_of_crb(cfg):
    """Seeded Monte Carlo: one reflector in white noise, integrated SNR rho over all rx x samples."""
    rng = np.random.default_rng(20261213)
    f = cfg.freqs_hz
    n_rx, k = 4, f.shape[0]
    res = cfg.range_resolution_m
    bw = cfg.sampled_bandwidth_hz
    for snr_db in (10, 15, 20, 25, 30, 35, 40):
        rho = 10 ** (snr_db / 10)
        sigma = math.sqrt(n_rx * k / rho)
        errs = []
        for _ in range(300):
            r_true = 0.25 + rng.uniform(-0.5, 0.5) * res
            x = echo(f, r_true, phases=rng.uniform(0, 2 * np.pi, n_rx))
            x = x + sigma / math.sqrt(2) * (rng.standard_normal((n_rx, k)) + 1j * rng.standard_normal((n_rx, k)))
            errs.append(refine_range(x, f, round(r_true / res) * res) - r_true)
        crb = C / (4 * math.pi * bw) * math.sqrt(6 / rho)  # physics.md
        std = float(np.std(errs))
        assert 0.7 * crb < std < 2.0 * crb, (snr_db, std, crb)


def test_phase_delta_exact_and_at_phase_bound(cfg):
    f = cfg.freqs_hz
    a, b = echo(f, 0.25, phases=[0.3] * 4), echo(f, 0.2508, phases=[0.3] * 4)
    assert phase_range_delta_m(a, b, f, 0.25) == pytest.approx(0.0008, abs=1e-10)
    rng = np.random.default_rng(5)
    rho = 10 ** (30 / 10)
    sigma = math.sqrt(4 * 256 / rho)
    d = []
    for _ in range(300):
        n1 = sigma / math.sqrt(2) * (rng.standard_normal((4, 256)) + 1j * rng.standard_normal((4, 256)))
        n2 = sigma / math.sqrt(2) * (rng.standard_normal((4, 256)) + 1j * rng.standard_normal((4, 256)))
        d.append(phase_range_delta_m(a + n1, b + n2, f, 0.25) - 0.0008)
    lam = C / float(np.mean(f))
    bound = lam / (4 * math.pi) / math.sqrt(rho)  # difference of two frames: sqrt(2) x the one-frame bound
    assert 0.7 * bound < np.std(d) < 1.5 * bound


@pytest.mark.parametrize("jump_m", [0.0, 0.002])
def test_phase_tracker_follows_slow_motion(cfg, jump_m):
    """0.8 mm per frame (40 mm/s at 50 Hz) over 24 cm at 30 dB; optionally one 2 mm jump (> lambda/4: a
    phase slip the tracker must detect and recover from)."""
    f = cfg.freqs_hz
    rng = np.random.default_rng(6)
    sigma = math.sqrt(4 * 256 / 10 ** (30 / 10))
    trk = PhaseRangeTracker(f)
    errs = []
    for t in range(300):
        r_true = 0.28 - 0.0008 * t - (jump_m if t >= 150 else 0.0)
        x = echo(f, r_true, phases=[0.5] * 4)
        x = x + sigma / math.sqrt(2) * (rng.standard_normal((4, 256)) + 1j * rng.standard_normal((4, 256)))
        est = trk.update(x, round(r_true / cfg.range_resolution_m) * cfg.range_resolution_m)
        errs.append(est - r_true)
    ml_bound = C / (4 * math.pi * cfg.sampled_bandwidth_hz) * math.sqrt(6 / 10**3)  # one frame, 0.51 mm
    tail = np.array(errs[-100:])
    assert np.sqrt(np.mean(tail**2)) < 0.25 * ml_bound  # phase tracking beats one frame's frequency estimate
    assert trk.n_slips == (1 if jump_m else 0)
