"""Peak-based measurement stages (the baselines): spectrum argmax + parabola, zoom DFT, inter-frame phase.

All three start from the beamformed spectrum (``Spectrum.power`` [n_angle, n_range]): the range profile is
its maximum over the angles, its strongest local maxima (at most ``n_peaks``, within ``search_bins`` range
bins of the prior when one is given) are the coarse echoes. Refinement reuses :mod:`radareye.dsp.refine`:

- ``peak``: 3-point parabola on the grid's range profile (:func:`radareye.dsp.refine.parabolic_peak`);
- ``zoom``: the chosen direction's wideband array phase removed (:func:`radareye.dsp.refine.derotate_angle`),
  then a zoom DFT of +/- 0.75 bin and a parabola (TI's level-sensing recipe), ``method="ml"`` adds Newton
  steps to the exact single-echo maximum-likelihood range (:func:`radareye.dsp.refine.refine_range`);
- ``phase``: the strongest echo followed by :class:`radareye.dsp.refine.PhaseRangeTracker` (matched-filter
  phase between frames, anchored by the ML range).

Each models one echo per peak: an echo inside the same range bin pulls the estimate (the accuracy problem
the model-based stage in :mod:`radareye.measure.esprit` solves).
"""

from __future__ import annotations

import math

import numpy as np

from radareye.config import RadarConfig
from radareye.dsp.refine import PhaseRangeTracker, derotate_angle, parabolic_peak, refine_range
from radareye.dsp.types import AoaTofGrid, MountGeometry, Spectrum
from radareye.measure.base import Candidate, MeasureError, MeasureStage, check_r


class PeakStage(MeasureStage):
    """Argmax of the spectrum + parabolic interpolation in range.

    Args (besides those of :class:`MeasureStage`; a grid is required):
        n_peaks: most candidates per frame (local maxima of the range profile, strongest first).
        search_bins: with a prior, only peaks within this many range bins of it are kept.
        spacing_m: element spacing d [m] (default lambda/2 at the centre frequency, as the beamformer).
    """

    def __init__(
        self,
        cfg: RadarConfig,
        grid: AoaTofGrid | None = None,
        geometry: MountGeometry | None = None,
        range_window_m: tuple[float, float] | None = None,
        n_peaks: int = 3,
        search_bins: float = 0.5,
        spacing_m: float | None = None,
    ) -> None:
        if grid is None:
            raise MeasureError(f"{type(self).__name__} needs the grid of the spectra")
        super().__init__(cfg, grid, geometry, range_window_m)
        self.n_peaks = int(n_peaks)
        self.search_bins = float(search_bins)
        self.spacing_m = cfg.wavelength_m / 2.0 if spacing_m is None else float(spacing_m)
        self._ranges = np.asarray(grid.ranges_m, dtype=np.float64)
        self._angles = np.asarray(grid.angles_rad, dtype=np.float64)
        self._norm = float(cfg.num_rx * cfg.num_samples)
        lo, hi = self.range_window
        self._in_window = (self._ranges >= lo) & (self._ranges <= hi)

    def _coarse(self, spectrum: Spectrum, prior_range_m: float | None) -> list[tuple[int, int, float, float]]:
        """(angle index, range index, fractional range index, peak height) of the strongest local maxima."""
        power = np.asarray(spectrum.power, dtype=np.float64)
        if power.shape != self.grid.shape:
            raise MeasureError(
                f"spectrum of frame {spectrum.frame_index} has shape {power.shape}, the stage's grid {self.grid.shape}"
            )
        prof = power.max(axis=0)
        n = prof.shape[0]
        ok = self._in_window.copy()
        if prior_range_m is not None and math.isfinite(prior_range_m):
            ok &= np.abs(self._ranges - prior_range_m) <= self.search_bins * self.cfg.range_resolution_m
        if not ok.any() or not np.isfinite(prof[ok]).all():
            return []
        left = np.concatenate([[-np.inf], prof[:-1]])
        right = np.concatenate([prof[1:], [-np.inf]])
        is_max = ok & (prof >= left) & (prof >= right)
        idx = np.flatnonzero(is_max)
        if idx.shape[0] == 0:  # monotone inside the search region: its highest cell
            sel = np.flatnonzero(ok)
            idx = sel[[int(np.argmax(prof[sel]))]]
        idx = idx[np.argsort(-prof[idx])][: self.n_peaks]
        out = []
        for j in idx:
            frac, height = parabolic_peak(prof, int(j)) if 0 < j < n - 1 else (float(j), float(prof[j]))
            out.append((int(np.argmax(power[:, j])), int(j), frac, height))
        return out

    def _range_at(self, frac: float) -> float:
        return float(np.interp(frac, np.arange(self._ranges.shape[0]), self._ranges))

    def measure(self, spectrum: Spectrum, prior_range_m: float | None = None) -> list[Candidate]:
        return [
            Candidate(self._range_at(frac), float(self._angles[i]), complex(h / self._norm))
            for i, _, frac, h in self._coarse(spectrum, prior_range_m)
        ]


class ZoomStage(PeakStage):
    """Coarse peak of the spectrum, then :func:`radareye.dsp.refine.refine_range` on ``Spectrum.r`` after
    removing the peak direction's wideband array phase: ``method="zoom"`` (zoom DFT + parabola) or ``"ml"``
    (+ Newton to the single-echo maximum-likelihood range)."""

    def __init__(
        self,
        cfg: RadarConfig,
        grid: AoaTofGrid | None = None,
        geometry: MountGeometry | None = None,
        range_window_m: tuple[float, float] | None = None,
        n_peaks: int = 3,
        search_bins: float = 0.5,
        spacing_m: float | None = None,
        method: str = "zoom",
    ) -> None:
        super().__init__(cfg, grid, geometry, range_window_m, n_peaks, search_bins, spacing_m)
        if method not in ("zoom", "ml"):
            raise MeasureError(f"ZoomStage: unknown method {method!r} (zoom, ml)")
        self.method = method
        self._freqs = np.asarray(cfg.freqs_hz, dtype=np.float64)

    def measure(self, spectrum: Spectrum, prior_range_m: float | None = None) -> list[Candidate]:
        x = check_r(self.cfg, spectrum)
        out = []
        for i, _, frac, h in self._coarse(spectrum, prior_range_m):
            xd = derotate_angle(x, self._freqs, float(self._angles[i]), self.spacing_m)
            r = refine_range(xd, self._freqs, self._range_at(frac), method=self.method)
            out.append(Candidate(r, float(self._angles[i]), complex(h / self._norm)))
        return out


class PhaseStage(PeakStage):
    """The strongest peak (near the prior), followed between frames by
    :class:`radareye.dsp.refine.PhaseRangeTracker` (phase for the fine motion, ML range as the anchor).
    Stateful: call :meth:`reset` between streams. ``anchor_gain``: the tracker's pull towards the ML range."""

    def __init__(
        self,
        cfg: RadarConfig,
        grid: AoaTofGrid | None = None,
        geometry: MountGeometry | None = None,
        range_window_m: tuple[float, float] | None = None,
        n_peaks: int = 1,
        search_bins: float = 0.5,
        spacing_m: float | None = None,
        anchor_gain: float = 0.02,
    ) -> None:
        super().__init__(cfg, grid, geometry, range_window_m, n_peaks, search_bins, spacing_m)
        self._freqs = np.asarray(cfg.freqs_hz, dtype=np.float64)
        self._tracker = PhaseRangeTracker(self._freqs, anchor_gain=anchor_gain)
        self._angle = math.nan

    def reset(self) -> None:
        self._tracker.reset()
        self._angle = math.nan

    def measure(self, spectrum: Spectrum, prior_range_m: float | None = None) -> list[Candidate]:
        x = check_r(self.cfg, spectrum)
        coarse = self._coarse(spectrum, prior_range_m)
        if not coarse:
            return []
        i, _, frac, h = coarse[0]
        if math.isnan(self._angle):
            self._angle = float(self._angles[i])
        xd = derotate_angle(x, self._freqs, self._angle, self.spacing_m)
        r = self._tracker.update(xd, self._range_at(frac))
        return [Candidate(r, self._angle, complex(h / self._norm))]
