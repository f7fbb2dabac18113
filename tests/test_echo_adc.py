"""sim.echo.adc against closed-form FMCW signals and a literal per-sample implementation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from radareye.config import default_config
from sim.echo.adc import ISOTROPIC, AntennaPattern, adc_from_echoes, beat_signal
from sim.echo.base import Echoes

C = 299_792_458.0  # independent of the code under test


def _echo(range_m, amp=1e-3, direction=(0.0, 0.0, 1.0), v=0.0) -> Echoes:
    r = np.atleast_1d(np.asarray(range_m, dtype=float))
    d = np.asarray(direction, dtype=float).reshape(-1, 3)
    d = np.broadcast_to(d / np.linalg.norm(d, axis=1, keepdims=True), (r.size, 3)).copy()
    return Echoes(
        delay_s=2 * r / C,
        amplitude=np.broadcast_to(np.asarray(amp, dtype=complex), r.shape).copy(),
        direction=d,
        velocity_m_per_s=np.broadcast_to(np.asarray(v, dtype=float), r.shape).copy(),
        label=np.array(["t"] * r.size, dtype=object),
    )


def test_static_point_reflector_peaks_at_closed_form_bin():
    cfg = default_config()
    p = cfg.profile
    n = p.num_adc_samples
    for range_m in (0.2734, 0.5, 1.1111):
        adc = adc_from_echoes(_echo(range_m), cfg, rng=None, leakage=False, hpf=False, antenna=ISOTROPIC)
        assert adc.dtype == np.complex64 and adc.shape == cfg.frame_shape
        zp = 64
        spec = np.abs(np.fft.fft(adc[0, 0].astype(complex) * np.hanning(n), n * zp)) ** 2
        peak_bin = np.argmax(spec) / zp
        expected = range_m * 2 * p.slope_hz_per_s * n / (C * p.sample_rate_hz)
        assert abs(peak_bin - expected) < 0.03, (range_m, peak_bin, expected)


def test_array_phase_matches_plane_wave_steering():
    cfg = default_config()
    fk = cfg.freqs_hz
    d = C / (0.5 * (fk[0] + fk[-1])) / 2
    for phi_deg in (-40.0, 12.0, 33.0):
        phi = math.radians(phi_deg)
        e = _echo(0.4, direction=(math.sin(phi), 0.0, math.cos(phi)))
        x = beat_signal(e, cfg)  # noise-free, unquantized
        for m in range(1, cfg.num_rx):
            ratio = x[0, m] / x[0, 0]
            want = np.exp(-2j * np.pi * fk * d * m * math.sin(phi) / C)
            np.testing.assert_allclose(ratio, want, rtol=0, atol=2e-6)


def test_fast_matches_literal_implementation_with_motion():
    cfg = default_config()
    p = cfg.profile
    rng = np.random.default_rng(3)
    P = 7
    r = rng.uniform(0.05, 1.5, P)
    dirs = rng.normal(size=(P, 3))
    dirs[:, 2] = np.abs(dirs[:, 2]) + 0.5
    e = Echoes(
        delay_s=2 * r / C,
        amplitude=rng.normal(size=P) + 1j * rng.normal(size=P),
        direction=dirs / np.linalg.norm(dirs, axis=1, keepdims=True),
        velocity_m_per_s=np.r_[np.zeros(3), rng.uniform(-2, 2, P - 3)],  # static and moving paths
        label=np.array(["x"] * P, dtype=object),
    )
    fast = beat_signal(e, cfg)
    nc, nm, nk = cfg.frame_shape
    d = cfg.wavelength_m / 2
    slow = np.zeros((nc, nm, nk), complex)
    for i in range(P):
        for c in range(nc):
            for m in range(nm):
                for k in range(nk):
                    t_k = p.adc_start_time_s + k / p.sample_rate_hz
                    t = c * (p.idle_time_s + p.ramp_end_time_s) + t_k
                    tau = e.delay_s[i] + 2 * e.velocity_m_per_s[i] * t / C - m * d * e.direction[i, 0] / C
                    f = p.start_freq_hz + p.slope_hz_per_s * t_k
                    slow[c, m, k] += e.amplitude[i] * np.exp(
                        2j * np.pi * (f * tau - 0.5 * p.slope_hz_per_s * e.delay_s[i] ** 2)
                    )
    np.testing.assert_allclose(fast, slow, rtol=0, atol=2e-6 * np.abs(slow).max())


def test_radial_motion_advances_phase_between_chirps():
    cfg = default_config()
    v = 0.05
    x = beat_signal(_echo(0.3, v=v), cfg)
    fk = cfg.freqs_hz
    dphi = np.angle(x[1, 0] / x[0, 0])
    want = np.angle(np.exp(2j * np.pi * fk * 2 * v * cfg.chirp_period_s / C))
    np.testing.assert_allclose(dphi, want, atol=2e-6)


def test_noise_level_follows_ktbf():
    cfg = default_config()
    rng = np.random.default_rng(0)
    empty = _echo(np.zeros(0))
    adc = adc_from_echoes(empty, cfg, rng=rng, leakage=False, quantize=False, noise_figure_db=12.0)
    # -174 dBm/Hz + 10 log10(fs) + NF, then +30 dB RX gain, against +10 dBm ADC full scale
    noise_dbm = -173.975 + 10 * math.log10(cfg.sample_rate_hz) + 12.0
    rms_counts = 32767 * 10 ** ((noise_dbm + 30.0 - 10.0) / 20)
    measured = np.sqrt(np.mean(np.abs(adc) ** 2))
    assert cfg.profile.rx_gain_db == 30
    assert measured == pytest.approx(rms_counts, rel=0.03)


def test_tone_amplitude_power_scaling_and_hpf():
    cfg = default_config()
    range_m = 0.3
    a = 1e-3
    with_hpf = adc_from_echoes(_echo(range_m, amp=a), cfg, leakage=False, antenna=ISOTROPIC, quantize=False)
    no_hpf = adc_from_echoes(_echo(range_m, amp=a), cfg, leakage=False, antenna=ISOTROPIC, hpf=False, quantize=False)
    # amplitude: 32767 * sqrt(Ptx |a|^2 / Pfs), Ptx = 12 dBm, Pfs = 10 dBm - 30 dB at the input
    want = 32767 * a * 10 ** ((12.0 - (10.0 - 30.0)) / 20)
    assert np.abs(no_hpf).mean() == pytest.approx(want, rel=1e-4)
    fb = 2 * cfg.slope_hz_per_s * range_m / C
    h = 1.0
    for fc in (175e3, 350e3):
        h *= (fb / fc) / math.sqrt(1 + (fb / fc) ** 2)
    assert np.abs(with_hpf).mean() / np.abs(no_hpf).mean() == pytest.approx(h, rel=1e-6)


def test_quantization_and_clipping():
    cfg = default_config()
    adc = adc_from_echoes(_echo(0.5, amp=1.0), cfg, leakage=False)  # far above full scale
    assert np.all(np.abs(adc.real) <= 32768) and np.all(np.abs(adc.imag) <= 32768)
    assert adc.real.max() == 32767 and adc.real.min() == -32768
    assert np.all(adc.real == np.rint(adc.real))


def test_isk_pattern_halves_power_at_beamwidth_edges():
    pat = AntennaPattern()
    g0 = 10**0.7
    az = math.radians(45.0)
    el = math.radians(20.0)
    g = pat.power_gain(np.array([[0, 0, 1.0], [math.sin(az), 0, math.cos(az)], [0, math.sin(el), math.cos(el)]]))
    np.testing.assert_allclose(g / g0, [1.0, 0.5, 0.5], rtol=1e-9)


def test_leakage_appears_at_a_few_cm():
    cfg = default_config()
    adc = adc_from_echoes(_echo(np.zeros(0)), cfg, leakage=True, hpf=False, quantize=False, leakage_range_m=0.1)
    spec = np.abs(np.fft.fft(adc[0, 0].astype(complex))) ** 2
    assert np.argmax(spec) == round(0.1 / cfg.range_resolution_m)
