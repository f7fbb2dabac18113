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


# ---------------------------------------------------------------------------------------------------------
# Finite circular mirror: the specular point and its physical-optics edge ring, fitted as one tied pair
# ---------------------------------------------------------------------------------------------------------

_DISC_ORDER = 12  # Taylor order of the matched filter's envelope in the range offset (|phase| < 1 rad: < 1e-10)
_DISC_RING = 32  # azimuth samples of the edge ring (periodic trapezoid: exact far beyond J_32 of the array term)
_DISC_RING_QUANTUM_M = 2e-5  # ring factors are cached on this range grid (F changes ~0.3 % per mm of range)
_disc_cache: dict[tuple[int, bytes], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
_ring_cache: dict[tuple, np.ndarray] = {}


def _disc_kernels(f: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(f_mean, V [K, P+1], powers) for the Taylor expansion exp(-j 4 pi fc_k d / c) = sum_p V[k, p] d^p."""
    key = (f.shape[0], f.tobytes())
    hit = _disc_cache.get(key)
    if hit is not None:
        return hit
    fbar = np.array(f.mean())
    w = -4.0 * np.pi * (f - fbar) / C_M_PER_S
    p = np.arange(_DISC_ORDER + 1)
    fact = np.array([math.factorial(int(i)) for i in p], dtype=np.float64)
    v = (1j * w[:, None]) ** p[None, :] / fact[None, :]
    out = (fbar, v.astype(np.complex128), p.astype(np.float64))
    if len(_disc_cache) > 16:
        _disc_cache.clear()
    _disc_cache[key] = out
    return out


_resid_cache: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}


def _residual_kernels(f: np.ndarray, bin_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Offsets [n] (every 0.2 bin over +/- 3 bins) and the zoom kernel exp(-j 4 pi f_k off / c) [K, n]."""
    key = (f.shape[0], f.tobytes())
    hit = _resid_cache.get(key)
    if hit is None:
        offs = np.arange(-3.0, 3.0 + 1e-9, 0.2) * bin_m
        hit = (offs, np.exp(-4j * np.pi * f[:, None] * offs[None, :] / C_M_PER_S))
        if len(_resid_cache) > 16:
            _resid_cache.clear()
        _resid_cache[key] = hit
    return hit


def _ring_factor_cached(
    f: np.ndarray, n_rx: int, spacing_m: float, range_m: float, radius_m: float, lateral_offset_m: float
) -> np.ndarray:
    q = round(range_m / _DISC_RING_QUANTUM_M)
    key = (f.shape[0], float(f[0]), float(f[-1]), n_rx, spacing_m, q, radius_m, lateral_offset_m)
    hit = _ring_cache.get(key)
    if hit is None:
        if len(_ring_cache) > 512:
            _ring_cache.clear()
        hit = disc_ring_factor(f, n_rx, spacing_m, q * _DISC_RING_QUANTUM_M, radius_m, lateral_offset_m)
        _ring_cache[key] = hit
    return hit


def disc_ring_factor(
    freqs_hz: np.ndarray,
    n_rx: int,
    spacing_m: float,
    range_m: float,
    radius_m: float,
    lateral_offset_m: float = 0.0,
) -> np.ndarray:
    """Per-antenna, per-frequency factor F[m, k] of the physical-optics edge ring of a disc of radius
    ``radius_m`` whose centre is ``range_m`` below element 0 along the normal, relative to one path at
    R_edge = sqrt(range^2 + radius^2 + offset^2) with amplitude weight range^2 / R_edge^2 of the mirror's.

    The ring is the mean over azimuth phi of paths to the boundary points (``_DISC_RING`` samples), each
    with weight h^2 / R_b(phi)^2 (the PO ring amplitude h / (2 R_b^2) over the mirror's 1 / (2 h)), delay
    2 R_b(phi) and the array phase exp(-j 2 pi f_k x_m u_x(phi) / c) of element m at x_m = m d along the
    array (u_x the direction cosine of the boundary point). ``lateral_offset_m``: element 0's distance from
    the disc axis along the array. On axis F[m, k] = J0(2 pi f_k m d a / (c R_edge)): the ring's spread in
    angle across the aperture, which is what separates the ring from the mirror when their amplitudes are
    both free (see :func:`refine_range_disc`). complex128 [n_rx, K].
    """
    f = np.asarray(freqs_hz, dtype=np.float64)
    phi = 2.0 * np.pi * (np.arange(_DISC_RING) + 0.5) / _DISC_RING
    h = float(range_m)
    a = float(radius_m)
    dx = float(lateral_offset_m)
    bx = a * np.cos(phi) - dx  # boundary point relative to element 0 (x along the array)
    by = a * np.sin(phi)
    rb = np.sqrt(h * h + bx * bx + by * by)
    re = math.sqrt(h * h + a * a + dx * dx)
    w = (re * re) / (rb * rb) / _DISC_RING  # weight relative to h^2 / R_edge^2
    xm = np.arange(n_rx, dtype=np.float64) * float(spacing_m)
    # cycles: 2 f (R_b - R_edge) / c - f x_m u_x / c, u_x = bx / R_b
    cyc = (2.0 * (rb - re))[None, None, :] - xm[:, None, None] * (bx / rb)[None, None, :]
    ph = np.exp(2j * np.pi * f[None, :, None] * cyc / C_M_PER_S)  # [M, K, ring]
    return ph @ w.astype(np.complex128)


def refine_range_disc(
    x: np.ndarray,
    freqs_hz: np.ndarray,
    coarse_range_m: float,
    radius_m: float,
    spacing_m: float | None = None,
    angle_rad: float = 0.0,
    search_m: float = 0.008,
    lateral_offset_m: float = 0.0,
    n_grid: int = 17,
    clutter_ranges_m: np.ndarray | list[float] | None = None,
    n_extra: int = 0,
) -> tuple[float, dict[str, float | complex]]:
    """Range [m] of the specular point of a finite circular mirror (a liquid surface in a round container)
    seen on axis: the maximum-likelihood fit of the physically tied pair

        x[m, k] = A s_k(R) + B F[m, k] s_k(R_edge(R)) + noise,   s_k(R) = exp(+j 4 pi f_k R / c),

    R_edge = sqrt(R^2 + a^2 + offset^2) the edge ring (:func:`disc_ring_factor` F), A and B free complex
    amplitudes shared by the antennas (linear least squares), R the one nonlinear parameter. Physical
    optics gives B / A = -R^2 / R_edge^2 (about -0.97); it is left free, so a wrong reflection strength of
    the rim region, the antenna pattern at the ring's angle, or the wall/surface corner (same delay) do not
    bias R. Why that is identifiable: R_edge - R is 2.7-3.5 mm, a fifteenth of a range bin, so on one
    antenna s(R) and s(R_edge) span nearly the same plane for every R nearby (free per-antenna amplitudes
    give a bound of 3-35 mm at 30 dB); the ring's angular spread makes its weight differ across the aperture
    (F ~ J0: 1, 0.93, 0.73, 0.45 on the four RX at R = 0.23 m), which pins R within 10-20 % of the
    single-echo bound. It therefore needs RX channels of matched gain and phase (calibrated hardware).

    A single-echo estimator measures the pair's centroid instead: mm-scale errors (see the tests).

    Search: J(R) = z^H G^-1 z (the power of x projected on the two columns) on ``n_grid`` points over
    ``coarse_range_m`` +/- ``search_m``, then parabolic steps to the maximum. The matched filter is a
    Taylor series of the envelope in the range offset, so every J evaluation is a few small polynomial
    products (the carrier phase cancels in J); one K-point derotation and one [M+1, K] x [K, 13] product
    per frame.

    Args:
        x: complex [rx, samples] (or [samples], one antenna: then F = 1, and R is weakly determined) chirp-
            combined received vector, device convention of :mod:`radareye.dsp.beamform`.
        freqs_hz: float [samples] RF frequency of each sample (``cfg.freqs_hz``).
        coarse_range_m: starting one-way range [m] (a single-echo estimate of the pair is fine).
        radius_m: the container's inner radius a [m] (``MountGeometry.container_radius_m``).
        spacing_m: RX spacing d [m] (default lambda/2 at the mean frequency).
        angle_rad: direction of the mirror echo: its wideband array phase is removed first.
        search_m: half-width of the search around the coarse range [m].
        lateral_offset_m: element 0's distance from the container axis along the array [m].
        n_grid: points of the coarse search.
        clutter_ranges_m: float [Q] one-way ranges [m] of static echoes inside the lobe (rim, table, bottom:
            from the geometry or learned before the pour), each a column with a free complex amplitude per
            antenna (any angular structure), projected out of the model, not subtracted from the data. A
            clutter range within a few mm of the surface makes the model nearly singular: leave it out then.
    Returns:
        (range_m, info): info holds ``amp_mirror`` A, ``amp_edge`` B (complex, ADC units per sample),
        ``ratio`` B/A, ``power_fraction`` (the share of ||x||^2 the pair explains beyond the clutter columns),
        ``edge_range_m`` and ``n_clutter`` (clutter columns used).
    """
    x = _as_2d(x)
    f = np.asarray(freqs_hz, dtype=np.float64)
    if x.shape[1] != f.shape[0]:
        raise RadarEyeError(f"refine_range_disc: x has {x.shape[1]} samples, freqs_hz {f.shape[0]}")
    if not (radius_m > 0.0 and math.isfinite(radius_m)):
        raise RadarEyeError(f"refine_range_disc: radius_m must be positive, got {radius_m}")
    if not (coarse_range_m > 0.0 and math.isfinite(coarse_range_m)):
        raise RadarEyeError(f"refine_range_disc: coarse_range_m must be positive, got {coarse_range_m}")
    m_rx = x.shape[0]
    d = C_M_PER_S / float(f.mean()) / 2.0 if spacing_m is None else float(spacing_m)
    if angle_rad != 0.0:
        x = derotate_angle(x, f, angle_rad, d)
    fbar, v, pw = _disc_kernels(f)
    fbar = float(fbar)
    r0 = float(coarse_range_m)
    a2 = float(radius_m) ** 2 + float(lateral_offset_m) ** 2
    xd = x.astype(np.complex128) * np.exp(-4j * np.pi * f * r0 / C_M_PER_S)[None, :]  # [M, K] about r0

    n_p = v.shape[1]
    qd = None
    if clutter_ranges_m is not None and len(clutter_ranges_m):
        rq = np.asarray(clutter_ranges_m, dtype=np.float64).reshape(-1)
        if not np.isfinite(rq).all():
            raise RadarEyeError(f"refine_range_disc: clutter_ranges_m must be finite, got {rq}")
        cols = np.exp(4j * np.pi * f[:, None] * (rq[None, :] - r0) / C_M_PER_S)  # [K, Q], derotated frame
        qd, _ = np.linalg.qr(cols)
        xd = xd - (xd @ qd.conj()) @ qd.T  # the data outside the clutter's span (per antenna)
    vc = v.conj()

    def setup(r_ring: float) -> tuple:
        fr = _ring_factor_cached(f, m_rx, d, r_ring, float(radius_m), float(lateral_offset_m))  # [M, K]
        y = np.vstack([xd.sum(axis=0), (fr.conj() * xd).sum(axis=0)])  # [2, K]: c1^H, c2^H per k
        mu = y @ v  # [2, P+1] Taylor coefficients of z1(delta), z2(delta) (envelopes)
        wk = fr.sum(axis=0)  # c1^H c2 weight per k
        nu = (wk.conj() @ v).conj()  # g(D) envelope: sum_k w_k exp(+j 4 pi fc_k D / c)
        t1 = t2 = None
        if qd is not None:  # the columns' components inside the clutter span, as Taylor series
            t1 = qd.conj().T @ vc  # [Q, P+1]
            t2 = qd.conj().T @ (fr[:, :, None] * vc[None, :, :])  # [M, Q, P+1]
        return mu, nu, float(m_rx * f.shape[0]), float(np.sum(np.abs(fr) ** 2)), t1, t2

    def cost(delta: np.ndarray, model: tuple):
        mu, nu, n1, n2, t1, t2 = model
        n = delta.shape[0]
        rr = r0 + delta
        de = np.sqrt(rr * rr + a2) - r0
        t = np.vander(np.concatenate([delta, de, de - delta]), n_p, increasing=True)  # [3n, P+1]
        z1 = t[:n] @ mu[0]
        z2 = t[n : 2 * n] @ mu[1]
        g = t[2 * n :] @ nu
        if t1 is not None:  # Gram of the two columns after projecting out the clutter (its amplitudes free)
            q1 = t1 @ t[:n].T  # [Q, n]
            q2 = t2 @ t[n : 2 * n].T  # [M, Q, n]
            n1 = n1 - m_rx * np.sum(np.abs(q1) ** 2, axis=0)
            n2 = n2 - np.sum(np.abs(q2) ** 2, axis=(0, 1))
            g = g - np.einsum("qn,mqn->n", q1.conj(), q2)
        det = n1 * n2 - (g.real * g.real + g.imag * g.imag)
        num = n2 * np.abs(z1) ** 2 + n1 * np.abs(z2) ** 2 - 2.0 * np.real(np.conj(z1) * g * z2)
        return num / det, z1, z2, g, det, n1, n2

    def maximize(model: tuple, lo: float, hi: float, n: int) -> float:
        grid = np.linspace(lo, hi, n)
        j = cost(grid, model)[0]
        i = min(max(int(np.argmax(j)), 1), n - 2)
        off = parabolic_offset(float(j[i - 1]), float(j[i]), float(j[i + 1]))
        return float(grid[i] + off * (grid[1] - grid[0]))

    model = setup(r0)
    delta = maximize(model, -search_m, search_m, n_grid)
    # the ring factor depends weakly on the range (its angle a / R_edge): recompute it there and polish
    model = setup(r0 + delta)
    span = 2.0 * search_m / (n_grid - 1)
    delta = maximize(model, delta - 0.5 * span, delta + 0.5 * span, 3)
    delta = maximize(model, delta - 0.1 * span, delta + 0.1 * span, 3)
    j, z1, z2, g, det, n1a, n2a = cost(np.array([delta]), model)
    z1c, z2c, gc, detc = complex(z1[0]), complex(z2[0]), complex(g[0]), float(det[0])
    n1 = float(np.broadcast_to(n1a, (1,))[0])
    n2 = float(np.broadcast_to(n2a, (1,))[0])
    # amplitudes: G^-1 z with G = [[n1, g], [g*, n2]] (envelope frame: carrier phases restored below)
    amp_a = (n2 * z1c - gc * z2c) / detc
    amp_b = (n1 * z2c - np.conj(gc) * z1c) / detc
    r = r0 + delta
    re = math.sqrt(r * r + a2)
    # the envelope frame drops each column's carrier phase exp(-j 4 pi fbar offset / c): restore it
    amp_a *= np.exp(-4j * np.pi * fbar * delta / C_M_PER_S)
    amp_b *= np.exp(-4j * np.pi * fbar * (re - r0) / C_M_PER_S)
    energy = float(np.sum(np.abs(x) ** 2))
    info: dict[str, float | complex] = {
        "amp_mirror": complex(amp_a),
        "amp_edge": complex(amp_b),
        "ratio": complex(amp_b / amp_a) if amp_a != 0 else complex(math.nan),
        "power_fraction": float(j[0]) / energy if energy > 0 else math.nan,
        "edge_range_m": re,
        "n_clutter": 0 if qd is None else int(qd.shape[1]),
    }
    if n_extra > 0:  # an unknown static echo in the lobe: the strongest peak of the residual becomes a column
        f_step = abs(float(f[-1] - f[0])) / max(f.shape[0] - 1, 1)
        bin_m = C_M_PER_S / (2.0 * f_step * f.shape[0])
        known = [] if clutter_ranges_m is None else [float(q) for q in np.asarray(clutter_ranges_m).reshape(-1)]
        res = x.astype(np.complex128) - amp_a * steer_pair_m(
            f, m_rx, d, r, float(radius_m), float(lateral_offset_m), amp_b / amp_a
        )
        if known:
            cols = np.exp(4j * np.pi * f[:, None] * np.asarray(known)[None, :] / C_M_PER_S)
            qk, _ = np.linalg.qr(cols)
            res = res - (res @ qk.conj()) @ qk.T
        offs, kern = _residual_kernels(f, bin_m)  # fixed offsets about r: one derotation, one product
        grid = r + offs  # every 0.2 bin over +/- 3 bins: ML polishes the peak
        keep = np.abs(offs) > search_m
        for q in known:
            keep &= np.abs(grid - q) > 0.1 * bin_m
        if keep.any():
            rd = res * np.exp(-4j * np.pi * f * r / C_M_PER_S)[None, :]
            prof = (np.abs(rd @ kern[:, keep]) ** 2).sum(axis=0)
            r_new = refine_range_ml(res, f, float(grid[keep][int(np.argmax(prof))]))
            if math.isfinite(r_new) and abs(r_new - r) > 0.75 * search_m:
                return refine_range_disc(
                    x, f, r, radius_m, d, 0.0, search_m, lateral_offset_m, n_grid, [*known, r_new], n_extra - 1
                )
    return r, info


def steer_pair_m(
    freqs_hz: np.ndarray,
    n_rx: int,
    spacing_m: float,
    range_m: float,
    radius_m: float,
    lateral_offset_m: float = 0.0,
    ratio: complex = -1.0,
) -> np.ndarray:
    """The finite-mirror pair of :func:`refine_range_disc` as a signal: s(R) + ratio * F * s(R_edge) on
    ``n_rx`` antennas, complex128 [n_rx, K] (unit mirror amplitude, device sign convention)."""
    f = np.asarray(freqs_hz, dtype=np.float64)
    re = math.sqrt(range_m**2 + radius_m**2 + lateral_offset_m**2)
    fr = _ring_factor_cached(f, n_rx, float(spacing_m), float(range_m), float(radius_m), float(lateral_offset_m))
    s1 = np.exp(4j * np.pi * f * range_m / C_M_PER_S)[None, :]
    return s1 + ratio * fr * np.exp(4j * np.pi * f * re / C_M_PER_S)[None, :]
