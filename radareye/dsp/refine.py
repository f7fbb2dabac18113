"""Sub-bin range refinement and the bounds it is measured against.

The range bin of the default waveform is c / (2 B) = 4.16 cm; levels are needed at sub-millimetre
resolution. Three refinements of a coarse range, from cheap to best:

- :func:`parabolic_peak`: 3-point parabola through a sampled magnitude peak (any spectrum axis).
- :func:`zoom_range_profile` / :func:`refine_range_ml`: the matched filter ("zoom DFT", a chirp-z transform
  on a fine range grid around the coarse range) evaluated at any range, then Newton steps on
  sum_m |X_m(R)|^2: the maximum-likelihood range of one reflector in white noise (per-antenna complex
  amplitudes free). It reaches the frequency-only Cramer-Rao bound c/(4 pi B) sqrt(6/rho) above the
  threshold SNR (see :func:`monte_carlo_range_std`).
- :func:`phase_range_delta_m` / :class:`PhaseRangeTracker`: the phase of the matched filter between frames:
  a range change dR turns it by 4 pi f_mean dR / c, so the change is measured at the phase bound
  lambda/(4 pi) / sqrt(2 rho) per frame as long as the surface moves less than lambda/4 per frame.

Signals follow the device convention of :mod:`radareye.dsp.beamform`: x[m, k] ~ A exp(+j 2 pi f_k (2 R / c
- m d sin(angle) / c)), ranges referenced to element 0. Integrated SNR rho = sum over all samples of the
frame of |signal|^2 / E|noise|^2 (complex noise power per sample), as in ``docs/physics.md``.
"""

from __future__ import annotations

import math

import numpy as np

from radareye.constants import C_M_PER_S
from radareye.errors import RadarEyeError

# ---------------------------------------------------------------------------------------------------------
# Bounds
# ---------------------------------------------------------------------------------------------------------


def crb_range_std_m(rho: float | np.ndarray, bandwidth_hz: float) -> float | np.ndarray:
    """Frequency-only ranging bound [m]: c / (4 pi B) * sqrt(6 / rho) (amplitude and phase unknown).

    ``rho``: integrated SNR (linear) over all samples of the frame; ``bandwidth_hz``: sampled bandwidth B.
    """
    return C_M_PER_S / (4.0 * math.pi * bandwidth_hz) * np.sqrt(6.0 / np.asarray(rho, dtype=np.float64))


def crb_range_std_exact_m(rho: float | np.ndarray, freqs_hz: np.ndarray) -> float | np.ndarray:
    """Exact frequency-only bound [m] for the sampled frequencies ``freqs_hz`` [K]:
    c/2 / (2 pi sqrt(2 rho var(f))), var(f) the spread of the sampled frequencies (-> the formula above for
    K >> 1: var(f) = B^2 (K^2 - 1) / (12 K^2))."""
    f = np.asarray(freqs_hz, dtype=np.float64)
    var_f = float(np.mean((f - f.mean()) ** 2))
    return C_M_PER_S / 2.0 / (2.0 * math.pi * np.sqrt(2.0 * np.asarray(rho, dtype=np.float64) * var_f))


def crb_phase_range_std_m(rho: float | np.ndarray, wavelength_m: float) -> float | np.ndarray:
    """Phase ranging bound [m]: lambda / (4 pi) / sqrt(2 rho) (one frame, known frequency)."""
    return wavelength_m / (4.0 * math.pi) / np.sqrt(2.0 * np.asarray(rho, dtype=np.float64))


def db_to_linear(snr_db: float | np.ndarray) -> float | np.ndarray:
    return 10.0 ** (np.asarray(snr_db, dtype=np.float64) / 10.0)


# ---------------------------------------------------------------------------------------------------------
# Parabolic interpolation
# ---------------------------------------------------------------------------------------------------------


def parabolic_offset(y_minus: float, y_0: float, y_plus: float) -> float:
    """Vertex offset (in samples, within [-0.5, 0.5] for a true local maximum) of the parabola through
    (-1, y_minus), (0, y_0), (1, y_plus); 0 when the three points are collinear."""
    den = y_minus - 2.0 * y_0 + y_plus
    if den == 0.0 or not math.isfinite(den):
        return 0.0
    return float(np.clip(0.5 * (y_minus - y_plus) / den, -0.5, 0.5))


def parabolic_peak(values: np.ndarray, index: int) -> tuple[float, float]:
    """Refine the maximum of a sampled 1-D curve ``values`` [n] at ``index``: (fractional index, height).
    At either end the sample itself is returned."""
    v = np.asarray(values, dtype=np.float64)
    if not 0 <= index < v.shape[0]:
        raise RadarEyeError(f"parabolic_peak: index {index} outside 0..{v.shape[0] - 1}")
    if index == 0 or index == v.shape[0] - 1:
        return float(index), float(v[index])
    a, b, c = v[index - 1], v[index], v[index + 1]
    d = parabolic_offset(a, b, c)
    return index + d, float(b - 0.25 * (a - c) * d)


# ---------------------------------------------------------------------------------------------------------
# Matched filter (zoom DFT) and maximum-likelihood refinement
# ---------------------------------------------------------------------------------------------------------


def _as_2d(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x)
    if x.ndim == 1:
        return x[None, :]
    if x.ndim != 2:
        raise RadarEyeError(f"expected a received vector [samples] or [rx, samples], got shape {x.shape}")
    return x


def derotate_angle(x: np.ndarray, freqs_hz: np.ndarray, angle_rad: float, spacing_m: float) -> np.ndarray:
    """Remove the (wideband) array phase of an echo from ``angle_rad``: x[m, k] * exp(+j 2 pi f_k m d
    sin(angle) / c), so that every antenna sees element 0's delay. complex128 [rx, samples]."""
    x = _as_2d(x).astype(np.complex128)
    f = np.asarray(freqs_hz, dtype=np.float64)
    m = np.arange(x.shape[0], dtype=np.float64)
    return x * np.exp(2j * np.pi * f[None, :] * m[:, None] * spacing_m * math.sin(angle_rad) / C_M_PER_S)


def zoom_range_profile(x: np.ndarray, freqs_hz: np.ndarray, ranges_m: np.ndarray) -> np.ndarray:
    """Matched filter X_m(R) = sum_k x[m, k] exp(-j 2 pi f_k 2 R / c) at arbitrary ranges (a zoom DFT).

    Args:
        x: complex [samples] or [rx, samples].
        freqs_hz: float [samples].
        ranges_m: float [n] one-way ranges.
    Returns:
        complex128 [rx, n] (rx = 1 for 1-D input).
    """
    x = _as_2d(x)
    f = np.asarray(freqs_hz, dtype=np.float64)
    e = np.exp(-4j * np.pi * f[:, None] * np.asarray(ranges_m, dtype=np.float64)[None, :] / C_M_PER_S)
    return x.astype(np.complex128) @ e


def refine_range_ml(
    x: np.ndarray,
    freqs_hz: np.ndarray,
    range0_m: float,
    n_iter: int = 6,
    angle_rad: float = 0.0,
    spacing_m: float | None = None,
) -> float:
    """Maximum-likelihood range [m] of one reflector near ``range0_m`` (within about a quarter of a range
    bin): Newton steps on J(R) = sum_m |X_m(R)|^2, the matched filter of :func:`zoom_range_profile`.

    ``angle_rad``/``spacing_m``: when given, the wideband array phase of that direction is removed first
    (:func:`derotate_angle`), so that all antennas share element 0's range.
    """
    x = _as_2d(x)
    if spacing_m is not None and angle_rad != 0.0:
        x = derotate_angle(x, freqs_hz, angle_rad, spacing_m)
    x = x.astype(np.complex128)
    f = np.asarray(freqs_hz, dtype=np.float64)
    fc = f - f.mean()
    w = -4.0 * np.pi * fc / C_M_PER_S  # d(phase)/dR of the centred kernel [rad/m]
    v = np.stack([np.ones_like(w), 1j * w, -(w**2)], axis=1)  # [K, 3]: X, dX/dR, d2X/dR2 kernels
    r = float(range0_m)
    step_max = C_M_PER_S / (2.0 * (f[-1] - f[0])) / 2.0
    for _ in range(n_iter):
        e = np.exp(-4j * np.pi * fc * r / C_M_PER_S)
        s = x @ (e[:, None] * v)  # [rx, 3]
        s0, s1, s2 = s[:, 0], s[:, 1], s[:, 2]
        g = 2.0 * float(np.real(np.vdot(s0, s1)))  # dJ/dR
        h = 2.0 * float(np.real(np.vdot(s1, s1) + np.vdot(s0, s2)))  # d2J/dR2
        if h >= 0.0:  # not in a peak's concave region: gradient step of bounded size
            step = math.copysign(step_max / 4.0, g) if g != 0.0 else 0.0
        else:
            step = -g / h
        step = min(max(step, -step_max), step_max)
        r += step
        if abs(step) < 1e-9:
            break
    return r


def refine_range_ml_rows(
    x: np.ndarray, freqs_hz: np.ndarray, range0_m: np.ndarray | float, n_iter: int = 4
) -> np.ndarray:
    """:func:`refine_range_ml` for each row of x [rx, samples] separately (each antenna its own range),
    vectorized: float64 [rx] ranges [m] from ``range0_m`` (scalar or [rx])."""
    x = _as_2d(x).astype(np.complex128)
    f = np.asarray(freqs_hz, dtype=np.float64)
    fc = f - f.mean()
    w = -4.0 * np.pi * fc / C_M_PER_S
    r = np.broadcast_to(np.asarray(range0_m, dtype=np.float64), (x.shape[0],)).copy()
    step_max = C_M_PER_S / (2.0 * (f[-1] - f[0])) / 2.0
    for _ in range(n_iter):
        xe = x * np.exp(-4j * np.pi * fc[None, :] * r[:, None] / C_M_PER_S)
        s0 = xe.sum(axis=1)
        s1 = xe @ (1j * w)
        s2 = xe @ (-(w**2))
        g = 2.0 * np.real(np.conj(s0) * s1)
        h = 2.0 * np.real(np.conj(s1) * s1 + np.conj(s0) * s2)
        step = np.where(h < 0.0, -g / np.where(h < 0.0, h, -1.0), np.sign(g) * step_max / 4.0)
        step = np.clip(step, -step_max, step_max)
        r += step
        if np.max(np.abs(step)) < 1e-9:
            break
    return r


def refine_range(
    x: np.ndarray,
    freqs_hz: np.ndarray,
    coarse_range_m: float,
    method: str = "ml",
    span_bins: float = 0.75,
    n_zoom: int = 13,
) -> float:
    """Refine a coarse range [m] with ``method``:

    - ``"zoom"``: zoom DFT over +/- ``span_bins`` range bins (``n_zoom`` points) and a 3-point parabola on
      sum_m |X_m|^2 at its maximum (TI's level-sensing lab recipe);
    - ``"ml"``: the zoom step, then :func:`refine_range_ml` (Newton to the exact maximum).

    ``x``: complex [samples] or [rx, samples]; the coarse range is a chosen bin, i.e. within half a bin of
    the reflector: the default +/- 0.75-bin search keeps noise peaks of other bins out (at low SNR they are
    what makes the error exceed the bound: the threshold effect, below ~12 dB integrated SNR here).
    """
    f = np.asarray(freqs_hz, dtype=np.float64)
    bin_m = C_M_PER_S / (2.0 * abs(f[-1] - f[0]) * f.shape[0] / max(f.shape[0] - 1, 1))
    grid = coarse_range_m + np.linspace(-span_bins, span_bins, n_zoom) * bin_m
    j = (np.abs(zoom_range_profile(x, f, grid)) ** 2).sum(axis=0)
    i = int(np.argmax(j))
    frac, _ = parabolic_peak(j, i)
    r = float(np.interp(frac, np.arange(n_zoom), grid))
    if method == "zoom":
        return r
    if method == "ml":
        return refine_range_ml(x, f, r)
    raise RadarEyeError(f"refine_range: unknown method {method!r} (zoom, ml)")


# ---------------------------------------------------------------------------------------------------------
# Phase-based refinement between frames
# ---------------------------------------------------------------------------------------------------------


def phase_range_delta_m(x_prev: np.ndarray, x_cur: np.ndarray, freqs_hz: np.ndarray, range_m: float) -> float:
    """Range change [m] of one reflector between two frames from the matched filter's phase at ``range_m``:
    dR = angle(sum_m X_cur,m conj(X_prev,m)) * c / (4 pi f_mean). Exact for a reflector of constant complex
    amplitude within the main lobe; unambiguous for |dR| < lambda/4 (phase within +/- pi)."""
    f = np.asarray(freqs_hz, dtype=np.float64)
    a = zoom_range_profile(x_prev, f, np.array([range_m]))[:, 0]
    b = zoom_range_profile(x_cur, f, np.array([range_m]))[:, 0]
    dphi = float(np.angle(np.vdot(a, b)))
    return dphi * C_M_PER_S / (4.0 * math.pi * float(f.mean()))


class PhaseRangeTracker:
    """Range of one slowly moving reflector, tracked by phase between frames and anchored by the ML range.

    Each :meth:`update` measures the frame-to-frame change by phase (:func:`phase_range_delta_m`, at the
    bound lambda/(4 pi)/sqrt(rho) for the difference of two frames) and pulls the accumulated range towards
    the frame's own ML range with gain max(1/n, ``anchor_gain``) at the n-th frame since the start (a
    complementary filter: phase for the fine motion, frequency to bound the drift; the 1/n start averages
    the ML estimates of the first frames, the floor lets it forget). The floor that balances phase drift
    against ML noise is about std(phase step) / std(ML), ~0.02 at 30 dB.

    A phase slip (the surface moved more than lambda/4 in one frame) shows as a persistent offset of the ML
    ranges from the prediction: when an average of the innovations (gain ``slip_gain``) exceeds ``reset_m``
    (default lambda/4) the tracker jumps by that average and restarts its 1/n averaging.
    """

    def __init__(
        self,
        freqs_hz: np.ndarray,
        anchor_gain: float = 0.02,
        reset_m: float | None = None,
        slip_gain: float = 0.1,
    ) -> None:
        self.freqs_hz = np.asarray(freqs_hz, dtype=np.float64)
        self.anchor_gain = float(anchor_gain)
        self.slip_gain = float(slip_gain)
        lam = C_M_PER_S / float(self.freqs_hz.mean())
        self.reset_m = lam / 4.0 if reset_m is None else float(reset_m)
        self.reset()

    def reset(self) -> None:
        #: tracked range [m] (NaN before the first frame).
        self.range_m = math.nan
        #: number of phase slips detected since the start.
        self.n_slips = 0
        self._prev: np.ndarray | None = None
        self._n = 0
        self._innov = 0.0

    def update(self, x: np.ndarray, coarse_range_m: float) -> float:
        """One frame's received vector x [rx, samples] and a coarse range [m] -> tracked range [m]."""
        x = _as_2d(x)
        r_ml = refine_range(x, self.freqs_hz, coarse_range_m if math.isnan(self.range_m) else self.range_m)
        if self._prev is None or math.isnan(self.range_m):
            self.range_m = r_ml
            self._n = 1
            self._innov = 0.0
        else:
            pred = self.range_m + phase_range_delta_m(self._prev, x, self.freqs_hz, self.range_m)
            innov = r_ml - pred
            self._innov += self.slip_gain * (innov - self._innov)
            if abs(self._innov) > self.reset_m:
                self.range_m = pred + self._innov
                self._n = 1
                self._innov = 0.0
                self.n_slips += 1
            else:
                self._n += 1
                self.range_m = pred + max(1.0 / self._n, self.anchor_gain) * innov
        self._prev = x.copy()
        return self.range_m


# ---------------------------------------------------------------------------------------------------------
# Monte-Carlo measurement against the bound (library code: the benchmark and the docs use it)
# ---------------------------------------------------------------------------------------------------------


def monte_carlo_range_std(
    freqs_hz: np.ndarray,
    snr_db: list[float] | np.ndarray,
    n_trials: int = 200,
    n_rx: int = 4,
    seed: int = 0,
    method: str = "ml",
    range_m: float = 0.25,
) -> list[dict[str, float]]:
    """Range error std of :func:`refine_range` for one reflector in white noise vs the bounds.

    Each trial draws a reflector at ``range_m`` + U(-half bin, half bin) with a random phase, seen from
    boresight on ``n_rx`` antennas, complex white noise scaled to the integrated SNR, starts from the
    nearest bin of the K-point range FFT grid (the coarse estimate) and refines.

    Returns one row per SNR: ``snr_db``, ``std_m``, ``bias_m``, ``crb_m`` (frequency-only bound),
    ``ratio`` = std / crb, ``crb_phase_m`` (phase bound, for reference).
    """
    rng = np.random.default_rng(seed)
    f = np.asarray(freqs_hz, dtype=np.float64)
    k = f.shape[0]
    bw = (f[-1] - f[0]) * k / max(k - 1, 1)
    bin_m = C_M_PER_S / (2.0 * bw)
    rows = []
    for snr in np.asarray(snr_db, dtype=np.float64):
        rho = float(db_to_linear(snr))
        sigma = math.sqrt(n_rx * k / rho)  # unit amplitude per sample: rho = n_rx * k / sigma^2
        err = np.empty(n_trials)
        for t in range(n_trials):
            r_true = range_m + rng.uniform(-0.5, 0.5) * bin_m
            phase = rng.uniform(0, 2 * np.pi, size=(n_rx, 1))
            x = np.exp(1j * (4 * np.pi * f[None, :] * r_true / C_M_PER_S + phase))
            x = x + sigma / math.sqrt(2) * (rng.standard_normal((n_rx, k)) + 1j * rng.standard_normal((n_rx, k)))
            coarse = round(r_true / bin_m) * bin_m
            err[t] = refine_range(x, f, coarse, method=method) - r_true
        rows.append(
            {
                "snr_db": float(snr),
                "std_m": float(err.std()),
                "bias_m": float(err.mean()),
                "crb_m": float(crb_range_std_exact_m(rho, f)),
                "ratio": float(err.std() / crb_range_std_exact_m(rho, f)),
                "crb_phase_m": float(crb_phase_range_std_m(rho, C_M_PER_S / float(f.mean()))),
            }
        )
    return rows
