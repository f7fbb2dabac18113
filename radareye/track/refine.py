"""Sub-cell range refinement at the cell a tracker chose, on top of :mod:`radareye.dsp.refine`.

Methods (``refine=`` option of the trackers):

- ``None``: the cell's grid range (resolution = the grid's range step, 2.3 mm at the default grid).
- ``"parabolic"`` (default): from the tracked cell, climb along range (``spectrum.power[i]``) to the local
  maximum of its lobe (at most ``max_climb`` cells), then a 3-point parabola through it
  (:func:`radareye.dsp.refine.parabolic_peak`); a few microseconds, needs nothing but the spectrum.
- ``"zoom"`` / ``"ml"``: :func:`radareye.dsp.refine.refine_range` on the received vector ``spectrum.r``
  (zoom DFT around the cell's range + parabola; ``ml`` adds Newton steps to the maximum-likelihood range),
  after removing the array phase of the surface echo's direction (``-tilt_rad``). They need the sampled
  frequencies: :meth:`RangeRefiner.set_waveform` (the pipeline calls it). Tens of microseconds.
- ``"phase"``: :class:`radareye.dsp.refine.PhaseRangeTracker`: inter-frame phase anchored by the ML range,
  valid while the surface moves less than lambda/4 per frame (stateful; reset with the tracker).
- ``"disc"``: :func:`radareye.dsp.refine.refine_range_disc`: the surface of a round container is a finite
  mirror, i.e. the specular point and its physical-optics edge ring ~3 mm further (one bin is 42 mm); the
  pair is fitted with the ring tied to the geometry (``geometry.container_radius_m``,
  ``geometry.lateral_offset_m``) and both amplitudes free, instead of the pair's centroid the single-echo
  methods measure. Needs the waveform like zoom/ml. Static echoes inside the lobe are columns of the model
  with free per-antenna amplitudes (projected out, not subtracted): the rim ring, at
  sqrt(rim depth^2 + radius^2) when ``geometry.container_height_m`` is known, plus any ranges put in
  :attr:`RangeRefiner.clutter_ranges_m` (e.g. learned from pre-pour frames); only those between
  ``DISC_CLUTTER_MIN_M`` and 3 range bins from the surface are used (closer ones would make the pair
  singular); ``DISC_EXTRA_ECHOES`` more (the table, unknown to the geometry) are found in the fit's residual.
  It fits ``spectrum.r_raw`` (before clutter suppression) when the pipeline has a clutter filter: the
  filter's single-point surface model would leave part of the pair in its background.
"""

from __future__ import annotations

import math

import numpy as np

from radareye.dsp import geometry as _geo
from radareye.dsp import refine as _dsp
from radareye.dsp.types import AoaTofGrid, MountGeometry, Spectrum

REFINE_METHODS = (None, "parabolic", "zoom", "ml", "phase", "disc")
#: "disc": static echoes nearer the surface than this [m] are left out of the model (nearly singular there).
DISC_CLUTTER_MIN_M = 0.006
#: "disc": unknown static echoes (the table, ...) taken from the fit's residual and added to the model.
DISC_EXTRA_ECHOES = 1


class RangeRefiner:
    """Range [m] of the echo at a tracked cell, refined below the grid step.

    Args:
        method: one of :data:`REFINE_METHODS`.
        grid: the spectra's grid.
        geometry: mounting geometry (the surface echo's direction for the array-phase removal).
        max_climb: cells the refinement may climb from the tracked cell to the lobe's local maximum along
            range before the parabola (4 cells = 9 mm at the default grid, a fifth of a range bin).
    """

    def __init__(self, method: str | None, grid: AoaTofGrid, geometry: MountGeometry, max_climb: int = 4) -> None:
        if method not in REFINE_METHODS:
            raise ValueError(f"unknown refinement {method!r}; choose one of {REFINE_METHODS}")
        self.method = method
        self.max_climb = int(max_climb)
        self.grid = grid
        self.geometry = geometry
        self._ranges = np.asarray(grid.ranges_m, dtype=np.float64)
        self.freqs_hz: np.ndarray | None = None
        self.spacing_m: float | None = None
        self._phase: _dsp.PhaseRangeTracker | None = None
        #: "disc": ranges [m] of static echoes to keep in the model besides the geometric rim (settable).
        self.clutter_ranges_m: tuple[float, ...] = ()
        self._rim_m = math.nan
        if geometry.container_height_m is not None:
            depth = float(geometry.radar_height_m - geometry.container_height_m)
            if depth > 0.0:
                self._rim_m = math.hypot(depth, float(geometry.container_radius_m))

    def set_waveform(self, freqs_hz: np.ndarray, spacing_m: float) -> None:
        """Sampled RF frequencies [K] (``cfg.freqs_hz``) and the RX spacing [m], for zoom/ml/phase."""
        self.freqs_hz = np.asarray(freqs_hz, dtype=np.float64)
        self.spacing_m = float(spacing_m)
        self.reset()

    def reset(self) -> None:
        self._phase = _dsp.PhaseRangeTracker(self.freqs_hz) if self.freqs_hz is not None else None

    def _grid_range(self, power_row: np.ndarray, j: int) -> float:
        # The tracked cell marks the echo's lobe; its peak may be a cell or two away (a path lags or leads
        # by a cell between moves): climb to the local maximum, at most ``max_climb`` cells, then the parabola.
        n = power_row.shape[0]
        for _ in range(self.max_climb):
            if j + 1 < n and power_row[j + 1] > power_row[j]:
                j += 1
            elif j > 0 and power_row[j - 1] > power_row[j]:
                j -= 1
            else:
                break
        if 0 < j < n - 1:  # 3-point parabola (radareye.dsp.refine.parabolic_offset, inlined: it runs per frame)
            a, b, c = float(power_row[j - 1]), float(power_row[j]), float(power_row[j + 1])
            den = a - 2.0 * b + c
            d = 0.5 * (a - c) / den if den < 0.0 else 0.0
            d = min(max(d, -0.5), 0.5)
            r0 = float(self._ranges[j])
            return r0 + d * (float(self._ranges[j + 1]) - r0 if d > 0 else r0 - float(self._ranges[j - 1]))
        return float(self._ranges[j])

    def refine(self, spectrum: Spectrum, i: int, j: int) -> float:
        """Refined one-way range [m] of the echo at cell (i, j) of ``spectrum``."""
        if self.method is None:
            return float(self._ranges[j])
        row = np.asarray(spectrum.power[i])
        coarse = self._grid_range(row, j)
        if self.method == "parabolic":
            return coarse
        if self.freqs_hz is None or self.spacing_m is None:
            raise ValueError(f"refine={self.method!r} needs the waveform: call set_waveform(cfg.freqs_hz, spacing_m)")
        # "disc" models the static echoes itself (columns projected out): it fits the data before clutter
        # suppression, whose single-point surface model would strip part of the mirror/edge pair
        use_raw = self.method == "disc" and spectrum.r_raw is not None
        x = np.asarray(spectrum.r_raw if use_raw else spectrum.r)
        angle = _geo.surface_angle_rad(self.geometry)
        if angle != 0.0:
            x = _dsp.derotate_angle(x, self.freqs_hz, angle, self.spacing_m)
        if self.method == "phase":
            assert self._phase is not None
            r = self._phase.update(x, coarse)
        elif self.method == "disc":
            bin_m = _dsp.C_M_PER_S / (2.0 * abs(float(self.freqs_hz[-1] - self.freqs_hz[0])))
            cl = [q for q in (self._rim_m, *self.clutter_ranges_m) if DISC_CLUTTER_MIN_M < abs(q - coarse) < 3 * bin_m]
            r, _ = _dsp.refine_range_disc(
                x,
                self.freqs_hz,
                coarse,
                self.geometry.container_radius_m,
                spacing_m=self.spacing_m,
                lateral_offset_m=self.geometry.lateral_offset_m,
                clutter_ranges_m=cl or None,
                n_extra=DISC_EXTRA_ECHOES,
            )
        else:
            r = _dsp.refine_range(x, self.freqs_hz, coarse, method=self.method)
        # A refinement that ran off (noise at low SNR) must not move the estimate out of the tracked cell's lobe.
        step = abs(self.grid.range_step_m) if self._ranges.shape[0] > 1 else math.inf
        return r if math.isfinite(r) and abs(r - coarse) <= max(3.0 * step, 0.01) else coarse
