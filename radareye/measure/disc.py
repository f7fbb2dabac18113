"""The ``disc`` measurement stage: the liquid surface of a round container as a finite circular mirror.

Seen from above on axis, the surface is not one echo: physical optics of a disc of radius a gives the
specular point at range R and the edge ring at sqrt(R^2 + a^2) with about equal and opposite amplitude,
2.7-3.5 mm apart at the default mount (one range bin is 42 mm). Single-echo estimators (``peak``, ``zoom``,
``ml``) measure the pair's centroid, mm away from R. This stage takes the coarse peaks of the spectrum like
:class:`radareye.measure.peak.ZoomStage` (argmax + zoom DFT + Newton: a start inside the pair's lobe) and
refines each with :func:`radareye.dsp.refine.refine_range_disc` (the tied pair: ring range and its weight
across the RX aperture from the geometry, both amplitudes free).

The container radius comes from ``geometry.container_radius_m`` (or the ``radius_m`` option); the radar's
offset from the container axis from ``geometry.lateral_offset_m`` (or ``lateral_offset_m``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from radareye.config import RadarConfig
from radareye.constants import C_M_PER_S
from radareye.dsp.refine import derotate_angle, refine_range, refine_range_disc
from radareye.dsp.types import AoaTofGrid, MountGeometry, Spectrum
from radareye.measure.base import Candidate, MeasureError, StaticModel, check_r
from radareye.measure.peak import PeakStage


class DiscStage(PeakStage):
    """Coarse spectrum peaks refined as the specular point of a finite circular mirror (see the module).

    Args (besides those of :class:`radareye.measure.peak.PeakStage`):
        radius_m: container inner radius a [m] (default ``geometry.container_radius_m``).
        lateral_offset_m: element 0's distance from the container axis along the array [m] (default
            ``geometry.lateral_offset_m``, else 0).
        search_m: half-width [m] of the disc fit's search around the single-echo start.
        n_extra: unknown static echoes the fit takes from its residual (``refine_range_disc(n_extra=)``).
        clutter_min_m: learned static echoes nearer a candidate than this [m] are left out of its model.

    :meth:`learn_static` reuses :meth:`radareye.measure.esprit.EspritStage.learn_static` (ESPRIT on the
    coherent mean of the pre-pour frames); the learned echoes within 3 range bins of a candidate become
    clutter columns of its fit (free per-antenna amplitudes), the geometric rim likewise when the
    container height is known.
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
        radius_m: float | None = None,
        lateral_offset_m: float | None = None,
        search_m: float = 0.008,
        n_extra: int = 1,
        clutter_min_m: float = 0.006,
    ) -> None:
        super().__init__(cfg, grid, geometry, range_window_m, n_peaks, search_bins, spacing_m)
        if radius_m is None:  # the geometry's, else MountGeometry's default (0.04 m)
            radius_m = (geometry if geometry is not None else MountGeometry(1.0)).container_radius_m
        if not (math.isfinite(radius_m) and radius_m > 0.0):
            raise MeasureError(f"DiscStage: radius_m must be positive, got {radius_m}")
        if lateral_offset_m is None:
            lateral_offset_m = geometry.lateral_offset_m if geometry is not None else 0.0
        self.radius_m = float(radius_m)
        self.lateral_offset_m = float(lateral_offset_m)
        self.search_m = float(search_m)
        self.n_extra = int(n_extra)
        self.clutter_min_m = float(clutter_min_m)
        self._freqs = np.asarray(cfg.freqs_hz, dtype=np.float64)
        self._static: StaticModel | None = None
        self._rim_m = math.nan
        if geometry is not None and geometry.container_height_m is not None:
            depth = float(geometry.radar_height_m - geometry.container_height_m)
            if depth > 0.0:
                self._rim_m = math.hypot(depth, self.radius_m)

    def learn_static(self, spectra: Sequence[Spectrum], surface_range_m: float | None = None) -> StaticModel:
        from radareye.measure.esprit import EspritStage

        learner = EspritStage(self.cfg, self.grid, self.geometry, self.range_window, spacing_m=self.spacing_m)
        self._static = learner.learn_static(spectra, surface_range_m)
        return self._static

    def reset(self) -> None:
        self._static = None

    def _clutter(self, r0: float) -> list[float]:
        known = [self._rim_m]
        if self._static is not None:
            known += [float(q) for q in np.asarray(self._static.ranges_m).reshape(-1)]
        lim = 3.0 * self.cfg.range_resolution_m
        return [q for q in known if self.clutter_min_m < abs(q - r0) < lim]

    def measure(self, spectrum: Spectrum, prior_range_m: float | None = None) -> list[Candidate]:
        x = check_r(self.cfg, spectrum)
        out = []
        for i, _, frac, _h in self._coarse(spectrum, prior_range_m):
            angle = float(self._angles[i])
            xd = derotate_angle(x, self._freqs, angle, self.spacing_m)
            r0 = refine_range(xd, self._freqs, self._range_at(frac), method="ml")
            if not (math.isfinite(r0) and r0 > self.radius_m * 0.1):
                continue
            r, info = refine_range_disc(
                xd,
                self._freqs,
                r0,
                self.radius_m,
                spacing_m=self.spacing_m,
                search_m=self.search_m,
                lateral_offset_m=self.lateral_offset_m,
                clutter_ranges_m=self._clutter(r0) or None,
                n_extra=self.n_extra,
            )
            amp = complex(info["amp_mirror"]) * complex(np.exp(4j * np.pi * self._freqs[0] * r / C_M_PER_S))
            out.append(Candidate(r, angle, amp))
        return out
