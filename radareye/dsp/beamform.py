"""The paper's AoA-ToF beamforming: a literal reference and an exact fast implementation.

Signal model and sign convention
--------------------------------
The received vector r stacks antennas x sampled frequencies: r[m, k], m = 0..M-1 (RX in channelCfg order,
uniform line with spacing d), k = 0..K-1 (ADC samples, RF frequency f_k = ``cfg.freqs_hz[k]``). The paper
writes the steering vector with ``exp(-j 2 pi f_k tau_j) exp(-j 2 pi f_k (m-1) d cos(theta_i) / c)``. The
IWR6843's beat signal has a *positive* beat frequency (a target at range R gives a range-FFT peak at bin
+R * 2 * slope * N / (c * fs)), i.e. its de-chirped sample is the conjugate of the paper's convention:

    r[m, k] ~ A * exp(+j 2 pi f_k (tau - m d sin(angle) / c)),   tau = 2 R / c,

for a point target at one-way range R seen at ``angle`` from boresight (``sin(angle) = cos(theta)`` of the
paper; an echo from positive angles reaches the +x elements, higher m, earlier). The steering vector used
here is therefore

    a_ij[m, k] = exp(+j 2 pi f_k (tau_j - m d sin(angle_i) / c)),     P(i, j) = |a_ij^H r|,

the paper's expression with both signs flipped to match the device. Note the wideband term: f_k (not the
centre frequency) multiplies the array phase.

Exact fast path
---------------
The steering is separable per antenna and frequency: a_ij[m, k] = T[j, k] * B[i, m, k] with
T[j, k] = exp(j 2 pi f_k tau_j) and B[i, m, k] = exp(-j 2 pi f_k m d sin(angle_i) / c). Hence

    a_ij^H r = sum_k conj(T[j, k]) * Y[i, k],     Y[i, k] = sum_m conj(B[i, m, k]) r[m, k],

one [n_angle, M] x [M] contraction per frequency and one complex matrix product [n_angle, K] x [K, n_range].
Both factors are precomputed in complex64: the cost per frame is n_angle * K * (M + n_range) complex
multiply-adds instead of n_angle * n_range * M * K.
"""

from __future__ import annotations

import functools
import math
from typing import Protocol

import numpy as np

from radareye.config import RadarConfig
from radareye.constants import C_M_PER_S
from radareye.dsp.geometry import container_range_window_m, leakage_exclusion_m, opening_angle_window_rad
from radareye.dsp.types import AoaTofGrid, MountGeometry, Spectrum
from radareye.errors import RadarEyeError
from radareye.frame import RadarFrame

WINDOWS = ("none", "hann")


class _Clutter(Protocol):
    def update(self, r: np.ndarray) -> np.ndarray: ...


def beamform_literal(r: np.ndarray, freqs_hz: np.ndarray, grid: AoaTofGrid, spacing_m: float) -> np.ndarray:
    """The paper's spectrum P(i, j) = |a_ij^H r|, computed literally with loops (slow reference).

    Args:
        r: complex [rx, samples] received vector (antennas x frequency points).
        freqs_hz: float [samples], the RF frequency of each sample [Hz].
        grid: the AoA-ToF grid (angles from boresight [rad], one-way ranges [m]).
        spacing_m: element spacing d of the receive line [m].

    Returns:
        float64 [n_angle, n_range]. See the module docstring for the (device) sign convention.
    """
    r = np.asarray(r)
    n_rx, n_k = r.shape
    freqs = [float(f) for f in np.asarray(freqs_hz, dtype=np.float64)]
    if len(freqs) != n_k:
        raise RadarEyeError(f"beamform_literal: {len(freqs)} frequencies for {n_k} samples")
    rows = [[complex(v) for v in row] for row in r]
    out = np.zeros(grid.shape, dtype=np.float64)
    two_pi = 2.0 * math.pi
    for i, angle in enumerate(grid.angles_rad):
        s = math.sin(float(angle))
        for j, rng in enumerate(grid.ranges_m):
            tau = 2.0 * float(rng) / C_M_PER_S
            acc = 0j
            for m in range(n_rx):
                for k in range(n_k):
                    phase = two_pi * freqs[k] * (tau - m * spacing_m * s / C_M_PER_S)
                    a = complex(math.cos(phase), math.sin(phase))
                    acc += a.conjugate() * rows[m][k]
            out[i, j] = abs(acc)
    return out


def make_grid(
    angle_window_rad: tuple[float, float],
    range_window_m: tuple[float, float],
    n_angle: int,
    n_range: int,
) -> AoaTofGrid:
    """A uniform grid: ``n_angle`` angles spanning ``angle_window_rad`` and ``n_range`` ranges spanning
    ``range_window_m`` (both ends included; a single point sits at the window's centre)."""
    if n_angle < 1 or n_range < 1:
        raise RadarEyeError(f"grid needs n_angle >= 1 and n_range >= 1, got {n_angle} x {n_range}")
    a0, a1 = angle_window_rad
    r0, r1 = range_window_m
    if r0 < 0 or not (r1 > r0 or (n_range == 1 and r1 == r0)):
        raise RadarEyeError(f"range window must satisfy 0 <= start < stop, got {range_window_m}")
    if a1 < a0:
        raise RadarEyeError(f"angle window must satisfy start <= stop, got {angle_window_rad}")
    angles = np.linspace(a0, a1, n_angle) if n_angle > 1 else np.array([(a0 + a1) / 2.0])
    ranges = np.linspace(r0, r1, n_range) if n_range > 1 else np.array([(r0 + r1) / 2.0])
    return AoaTofGrid(angles_rad=angles.astype(np.float64), ranges_m=ranges.astype(np.float64))


def default_grid(
    cfg: RadarConfig,
    geometry: MountGeometry,
    n_angle: int = 16,
    n_range: int = 64,
    range_margin_m: float = 0.02,
    leakage_range_m: float | None = None,
) -> AoaTofGrid:
    """The default region of interest for ``geometry``: ranges from the rim to the farthest bottom corner
    (plus ``range_margin_m`` each side, never nearer than ``leakage_range_m`` so the TX->RX leakage / LOS
    region stays out), angles the opening subtends at the rim.

    With the defaults (16 x 64) a 30 cm mount over a 10 cm deep cup samples range every ~2.3 mm (about
    1/18 of the 4.16 cm range bin), fine enough for the trackers' peak picking before sub-bin refinement.
    ``cfg`` is accepted so that the window can be checked against the waveform's unambiguous range.
    ``leakage_range_m`` None: two range bins beyond the TX->RX leakage echo
    (:func:`radareye.dsp.geometry.leakage_exclusion_m`), which matters when the container height is unknown
    and the window would otherwise start inside the leakage's main lobe.
    """
    if leakage_range_m is None:
        leakage_range_m = leakage_exclusion_m(cfg.range_resolution_m, geometry.radar_height_m)
    r_win = container_range_window_m(geometry, range_margin_m, leakage_range_m)
    if r_win[1] > cfg.max_range_m:
        raise RadarEyeError(
            f"{cfg.source}: range window up to {r_win[1]:.3f} m exceeds the waveform's "
            f"max range {cfg.max_range_m:.3f} m"
        )
    a_win = opening_angle_window_rad(geometry, leakage_range_m)
    return make_grid(a_win, r_win, n_angle, n_range)


def half_wavelength_spacing_m(cfg: RadarConfig) -> float:
    """lambda/2 at the centre of the sampled band [m] (2.43 mm at 61.8 GHz)."""
    return cfg.wavelength_m / 2.0


def window_weights(name: str, n: int) -> np.ndarray:
    """Window over the K samples: float64 [n]; ``"none"`` (ones) or ``"hann"``
    (``0.5 - 0.5 cos(2 pi (k + 1/2) / n)``, symmetric, no zero end points), scaled to unit mean so that
    the peak height of a point echo stays comparable between windows."""
    if name == "none":
        return np.ones(n)
    if name == "hann":
        w = 0.5 - 0.5 * np.cos(2.0 * np.pi * (np.arange(n) + 0.5) / n)
        return w / w.mean()
    raise RadarEyeError(f"unknown window {name!r}; choose one of {', '.join(WINDOWS)}")


def first_tx_chirps(cfg: RadarConfig) -> np.ndarray:
    """Indices of the frame's chirps transmitted by the first TX of the loop (TDM: the others are left out
    of the coherent combination, their virtual antennas would need a different array model)."""
    order = cfg.tx_order
    n = cfg.chirps_per_frame
    if not order:
        return np.arange(n)
    first = order[0]
    return np.array([c for c in range(n) if order[c % len(order)] == first], dtype=np.int64)


class Beamformer:
    """Frames -> the paper's AoA-ToF spectrum, exact and fast (see the module docstring).

    Args:
        cfg: the waveform (frequencies ``cfg.freqs_hz``, frame shape).
        grid: the AoA-ToF grid of the output.
        window: ``"none"`` or ``"hann"``: a window over the samples applied to r before the correlation
            (P = |a^H (w * r)|; the literal reference reproduces it as ``beamform_literal(w * r, ...)``).
        spacing_m: element spacing d [m]; default lambda/2 at the centre frequency.
        clutter: optional clutter filter (``radareye.dsp.clutter``), applied to r after chirp combination.
    """

    def __init__(
        self,
        cfg: RadarConfig,
        grid: AoaTofGrid,
        window: str = "none",
        spacing_m: float | None = None,
        clutter: _Clutter | None = None,
    ) -> None:
        self.cfg = cfg
        self.grid = grid
        self.window = window
        self.spacing_m = half_wavelength_spacing_m(cfg) if spacing_m is None else float(spacing_m)
        self.clutter = clutter
        self.freqs_hz = np.asarray(cfg.freqs_hz, dtype=np.float64)
        self.n_rx = cfg.num_rx
        self.n_samples = cfg.num_samples
        self._chirps = first_tx_chirps(cfg)
        self._all_chirps = len(self._chirps) == cfg.chirps_per_frame
        w = window_weights(window, self.n_samples)
        f = self.freqs_hz
        tau = 2.0 * np.asarray(grid.ranges_m, dtype=np.float64) / C_M_PER_S
        sin_a = np.sin(np.asarray(grid.angles_rad, dtype=np.float64))
        m = np.arange(self.n_rx, dtype=np.float64)
        # conj(B)[i, m, k] = exp(+j 2 pi f_k m d sin(angle_i) / c), with the window folded in: [n_angle, rx, K]
        ph_b = 2.0 * np.pi * f[None, None, :] * m[None, :, None] * self.spacing_m * sin_a[:, None, None] / C_M_PER_S
        self._bconj = (np.exp(1j * ph_b) * w[None, None, :]).astype(np.complex64)
        # conj(T)^T[k, j] = exp(-j 2 pi f_k tau_j): [K, n_range]
        self._tconj_t = np.exp(-2j * np.pi * f[:, None] * tau[None, :]).astype(np.complex64)
        self._y = np.empty((grid.shape[0], self.n_samples), dtype=np.complex64)

    def combine(self, adc: np.ndarray) -> np.ndarray:
        """Coherent combination of a frame's chirps: the mean over the chirps of the first TX (all chirps
        for a 1-TX config, whatever their number).

        Args:
            adc: complex [chirps, rx, samples] (``RadarFrame.adc``).
        Returns:
            complex64 [rx, samples].
        """
        adc = np.asarray(adc)
        if adc.ndim != 3 or adc.shape[1:] != (self.n_rx, self.n_samples):
            raise RadarEyeError(
                f"Beamformer.combine: frame shape {adc.shape} does not match the config's "
                f"[chirps, {self.n_rx}, {self.n_samples}] ({self.cfg.source})"
            )
        if not self._all_chirps:
            if adc.shape[0] != self.cfg.chirps_per_frame:
                raise RadarEyeError(
                    f"Beamformer.combine: {adc.shape[0]} chirps, the TDM config has {self.cfg.chirps_per_frame} "
                    f"({self.cfg.source}); cannot tell which chirps are the first TX's"
                )
            adc = adc[self._chirps]
        if adc.shape[0] == 0:
            raise RadarEyeError("Beamformer.combine: frame has no chirps")
        return adc.mean(axis=0, dtype=np.complex64)

    def power(self, r: np.ndarray) -> np.ndarray:
        """The spectrum |a_ij^H (w * r)| of one received vector.

        Args:
            r: complex [rx, samples].
        Returns:
            float32 [n_angle, n_range].
        """
        r = np.asarray(r, dtype=np.complex64)
        if r.shape != (self.n_rx, self.n_samples):
            raise RadarEyeError(
                f"Beamformer.power: r has shape {r.shape}, the config needs [{self.n_rx}, {self.n_samples}]"
            )
        y = self._y
        np.multiply(self._bconj[:, 0, :], r[0], out=y)
        for m in range(1, self.n_rx):
            y += self._bconj[:, m, :] * r[m]
        return np.abs(y @ self._tconj_t)

    def __call__(self, adc: np.ndarray, frame_index: int = 0, time_s: float = 0.0, complete: bool = True) -> Spectrum:
        """One frame's ADC cube [chirps, rx, samples] -> :class:`Spectrum` (chirps combined, clutter
        filter applied when one is set, spectrum on ``self.grid``)."""
        r_raw = self.combine(adc)
        r = r_raw if self.clutter is None else np.asarray(self.clutter.update(r_raw), dtype=np.complex64)
        return Spectrum(
            power=functools.partial(self.power, r),  # computed when first read
            grid=self.grid,
            r=r,
            frame_index=int(frame_index),
            time_s=float(time_s),
            complete=complete,
            r_raw=None if self.clutter is None else r_raw,
        )

    def process(self, frame: RadarFrame) -> Spectrum:
        """A :class:`radareye.frame.RadarFrame` -> :class:`Spectrum` (index, time and completeness kept)."""
        return self(frame.adc, frame.index, frame.time_s, frame.complete)
