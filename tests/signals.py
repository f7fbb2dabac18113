"""Closed-form received vectors for the measurement-stage tests (written here, independent of radareye.dsp).

``echo_sum`` is the chirp-combined received vector of point echoes in the device sign convention,
r[m, k] = sum_p A_p exp(j 2 pi f_k (2 R_p - m d sin(phi_p)) / c), d = lambda / 2 at the band centre;
``add_noise`` adds circular complex white noise.
"""

from __future__ import annotations

import math

import numpy as np

C_LIGHT_M_PER_S = 299_792_458.0


def echo_sum(cfg, echoes: list[tuple[float, complex, float]]) -> np.ndarray:  # noqa: ANN001 - a RadarConfig
    """complex128 [rx, samples]: the sum over ``echoes`` of (one-way range [m], complex amplitude [counts],
    angle from boresight [rad])."""
    f = np.asarray(cfg.freqs_hz)[None, :]
    m = np.arange(cfg.num_rx)[:, None]
    d = C_LIGHT_M_PER_S / cfg.center_freq_hz / 2.0
    x = np.zeros((cfg.num_rx, cfg.num_samples), dtype=complex)
    for r_m, amp, ang in echoes:
        x += amp * np.exp(2j * np.pi * f * (2 * r_m - m * d * np.sin(ang)) / C_LIGHT_M_PER_S)
    return x


def add_noise(x: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """``x`` plus complex white noise of total std ``sigma`` per sample (sigma^2 / 2 per component)."""
    return x + sigma / math.sqrt(2) * (rng.standard_normal(x.shape) + 1j * rng.standard_normal(x.shape))
