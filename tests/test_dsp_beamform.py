"""Beamforming: the fast spectrum against the literal reference, both against closed-form point targets."""

from __future__ import annotations

import math

import numpy as np
import pytest

from radareye.config import default_config, parse_cfg
from radareye.dsp.beamform import Beamformer, beamform_literal, default_grid, make_grid, window_weights
from radareye.dsp.clutter import BackgroundSubtraction
from radareye.dsp.types import MountGeometry, Spectrum
from radareye.errors import RadarEyeError
from tests.conftest import fixture_path

C = 299_792_458.0
GEO = MountGeometry(radar_height_m=0.30, container_radius_m=0.04, container_height_m=0.10)


def point_echo(freqs_hz, n_rx, spacing_m, range_m, angle_rad, amp=1.0 + 0j):
    """Closed-form device-convention echo: r[m, k] = A exp(j 2 pi f_k (2R/c - m d sin(angle)/c))."""
    m = np.arange(n_rx)[:, None]
    f = np.asarray(freqs_hz)[None, :]
    return amp * np.exp(2j * np.pi * f * (2 * range_m / C - m * spacing_m * math.sin(angle_rad) / C))


def rel_err(a, b):
    return float(np.max(np.abs(np.asarray(a, np.float64) - b)) / np.max(np.abs(b)))


@pytest.fixture(scope="module")
def cfg():
    return default_config()


@pytest.fixture(scope="module")
def grid(cfg):
    return default_grid(cfg, GEO)


def test_generator_matches_device_sign_convention(cfg):
    # The device doc: a target at R peaks at range-FFT bin +R * 2 * slope * N / (c * fs) (positive beat).
    r = point_echo(cfg.freqs_hz, 1, 0.0, 0.5, 0.0)[0]
    expect = 0.5 * 2 * cfg.slope_hz_per_s * cfg.num_samples / (C * cfg.sample_rate_hz)
    assert int(np.argmax(np.abs(np.fft.fft(r)))) == round(expect)


def test_fast_matches_literal_on_random_input(cfg, grid):
    rng = np.random.default_rng(1)
    r = (rng.standard_normal((4, 256)) + 1j * rng.standard_normal((4, 256))).astype(np.complex64) * 300
    bf = Beamformer(cfg, grid)
    lit = beamform_literal(r, cfg.freqs_hz, grid, bf.spacing_m)
    fast = bf.power(r)
    assert fast.dtype == np.float32 and fast.shape == grid.shape == (16, 64)
    assert rel_err(fast, lit) <= 1e-4
    assert np.linalg.norm(fast - lit) / np.linalg.norm(lit) <= 1e-4


@pytest.mark.parametrize("window", ["none", "hann"])
def test_point_targets_peak_where_they_are(cfg, window):
    grid = make_grid((-0.4, 0.4), (0.15, 0.35), 9, 21)
    bf = Beamformer(cfg, grid, window=window)
    i, j = 7, 12  # an on-grid target: |a^H r| = M * K * |A| exactly (no window)
    amp = 2.5 * np.exp(0.7j)
    r = point_echo(cfg.freqs_hz, 4, bf.spacing_m, grid.ranges_m[j], grid.angles_rad[i], amp)
    r = r + 0.3 * point_echo(cfg.freqs_hz, 4, bf.spacing_m, 0.18, -0.3)  # a second, weaker target
    w = window_weights(window, cfg.num_samples)
    lit = beamform_literal(w * r, cfg.freqs_hz, grid, bf.spacing_m)
    fast = bf.power(r.astype(np.complex64))
    assert rel_err(fast, lit) <= 1e-4
    assert np.unravel_index(np.argmax(fast), fast.shape) == (i, j)
    if window == "none":
        single = point_echo(cfg.freqs_hz, 4, bf.spacing_m, grid.ranges_m[j], grid.angles_rad[i], amp)
        p = beamform_literal(single, cfg.freqs_hz, grid, bf.spacing_m)
        assert p[i, j] == pytest.approx(4 * 256 * abs(amp), rel=1e-9)


def test_wideband_array_term_is_used(cfg):
    # At a wide angle the array phase differs between the band edges; the spectrum must reach M*K only
    # with f_k (not the centre frequency) in the array term.
    grid = make_grid((1.0, 1.0), (0.3, 0.3), 1, 1)
    bf = Beamformer(cfg, grid)
    r = point_echo(cfg.freqs_hz, 4, bf.spacing_m, 0.3, 1.0)
    assert float(bf.power(r.astype(np.complex64))[0, 0]) == pytest.approx(1024, rel=1e-5)
    fc = np.full_like(cfg.freqs_hz, cfg.center_freq_hz)
    m = np.arange(4)[:, None]
    narrow = np.exp(
        2j * np.pi * (cfg.freqs_hz[None, :] * 2 * 0.3 / C - fc[None, :] * m * bf.spacing_m * math.sin(1.0) / C)
    )
    assert float(bf.power(narrow.astype(np.complex64))[0, 0]) < 1024 * (1 - 1e-3)  # ~0.35 % lower


def test_positive_angle_is_not_mirrored(cfg):
    grid = make_grid((-0.5, 0.5), (0.25, 0.25), 11, 1)
    bf = Beamformer(cfg, grid)
    r = point_echo(cfg.freqs_hz, 4, bf.spacing_m, 0.25, 0.4)
    assert grid.angles_rad[int(np.argmax(bf.power(r.astype(np.complex64))[:, 0]))] == pytest.approx(0.4)


def test_call_combines_chirps_and_applies_clutter(cfg, grid):
    bf0 = Beamformer(cfg, grid)
    rng = np.random.default_rng(2)
    adc = (rng.standard_normal(cfg.frame_shape) + 1j * rng.standard_normal(cfg.frame_shape)).astype(np.complex64)
    bg = adc[0] * 0.5
    bf = Beamformer(cfg, grid, clutter=BackgroundSubtraction(bg))
    spec = bf(adc, frame_index=7, time_s=0.14, complete=False)
    assert isinstance(spec, Spectrum) and spec.frame_index == 7 and spec.time_s == 0.14 and not spec.complete
    assert spec.r.dtype == np.complex64 and spec.power.dtype == np.float32
    np.testing.assert_allclose(spec.r, adc.mean(axis=0) - bg, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(spec.power, bf0.power(adc.mean(axis=0) - bg), rtol=1e-5)
    with pytest.raises(RadarEyeError, match="frame shape"):
        bf(adc[:, :3])


def test_tdm_combines_first_tx_only():
    cfg = parse_cfg(fixture_path("cfg/ti_sdk_3_5_xwr68xx/profile_2d.cfg"))
    tx = cfg.tx_order
    assert len(tx) == 2 and tx[0] != tx[1]
    grid = make_grid((-0.2, 0.2), (0.5, 1.0), 3, 4)
    bf = Beamformer(cfg, grid)
    n = cfg.chirps_per_frame
    adc = np.zeros((n, cfg.num_rx, cfg.num_samples), np.complex64)
    adc[0::2] = 1.0  # first TX chirps
    adc[1::2] = 100.0  # second TX chirps: must not enter
    np.testing.assert_allclose(bf.combine(adc), 1.0)
    with pytest.raises(RadarEyeError, match="first TX"):
        bf.combine(adc[:5])


def test_default_grid_covers_container_and_excludes_leakage(cfg):
    g = default_grid(cfg, GEO, n_angle=16, n_range=64, range_margin_m=0.02)
    assert g.shape == (16, 64)
    assert g.ranges_m[0] == pytest.approx(0.20 - 0.02)
    assert g.ranges_m[-1] == pytest.approx(math.hypot(0.30, 0.04) + 0.02)
    assert g.angles_rad[-1] == pytest.approx(math.atan(0.04 / 0.20))
    assert g.angles_rad[0] == pytest.approx(-math.atan(0.04 / 0.20))
    assert g.range_step_m < cfg.range_resolution_m / 10
    g2 = default_grid(cfg, MountGeometry(radar_height_m=0.3, container_radius_m=0.04), leakage_range_m=0.06)
    assert g2.ranges_m[0] >= 0.06  # opening unknown: everything beyond the leakage region
    with pytest.raises(RadarEyeError):
        default_grid(cfg, MountGeometry(radar_height_m=0.1, container_height_m=0.2))


def _fixture_cfg():
    """The real capture's layout (3 TX TDM x 64 loops x 4 RX x 256 samples) on the default profile; its own
    profile was not published, and range *bins* do not depend on it."""
    import re

    from radareye.config import parse_cfg_text

    txt = default_config().to_cfg().replace("channelCfg 15 1 0", "channelCfg 15 7 0")
    txt = re.sub(
        r"chirpCfg 0 0 0 (.*) 1\n",
        lambda m: "".join(f"chirpCfg {i} {i} 0 {m.group(1)} {1 << i}\n" for i in range(3)),
        txt,
    )
    txt = txt.replace("frameCfg 0 0 4 0 20 1 0", "frameCfg 0 2 64 0 100 1 0")
    return parse_cfg_text(txt, source="fixture-layout.cfg")


@pytest.mark.parametrize("window", ["none", "hann"])
def test_real_capture_corner_reflector(window):
    """TI's corner reflector at range bin 38: the spectrum peaks there, at boresight, with the device's
    positive-beat sign (the conjugated data, i.e. the opposite convention, has no peak there)."""
    from radareye.io.replay import decode_frame

    path = fixture_path("raw_adc/iwr6843_dca1000_adc_data_Raw_0.bin")
    cfg = _fixture_cfg()
    assert cfg.frame_shape == (192, 4, 256) and cfg.tx_order == (0, 1, 2)
    adc = decode_frame(np.fromfile(path, dtype=np.int16), cfg, "IQ", "iiqq")
    res = cfg.range_resolution_m
    grid = make_grid((-1.0, 1.0), (30 * res, 46 * res), 21, 17)  # one point per range bin 30..46
    bf = Beamformer(cfg, grid, window=window)
    spec = bf(adc)
    i, j = np.unravel_index(np.argmax(spec.power), spec.power.shape)
    assert j + 30 == 38
    assert abs(grid.angles_rad[i]) < 0.15
    lit = beamform_literal(window_weights(window, 256) * spec.r, cfg.freqs_hz, grid, bf.spacing_m)
    assert rel_err(spec.power, lit) <= 1e-4
    mirrored = bf.power(np.conj(spec.r))
    assert mirrored[:, 8].max() < 0.2 * spec.power[i, j]
