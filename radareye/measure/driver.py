"""A measurement stage in front of a tracker, behind the tracker interface (drop-in for ``Pipeline``).

:class:`MeasuredTracker` quacks like a :class:`radareye.track.base.Tracker` (``grid``, ``set_waveform``,
``reset``, ``update(spectrum) -> LevelEstimate``, ``path``), so ``Pipeline(cfg, geometry,
tracker=MeasuredTracker(stage, tracker))`` runs beamforming -> surface measurement -> tracking::

    stage = make_stage("esprit", cfg, grid, geometry)
    inner = make_tracker("physics", grid, geometry)
    pipe = Pipeline(cfg, geometry, tracker=MeasuredTracker(stage, inner), grid=grid)

It is what ``Pipeline(cfg, geometry)`` builds for the physics tracker by default
(:data:`radareye.pipeline.DEFAULT_MEASURE`), so also ``radareye track`` and the benchmarks' ``physics``.

Per frame:

1. the first ``pre_frames`` frames are the pre-pour (static) scene: they are kept, and their candidates are
   the echoes of the static fit of all pre-pour frames so far (their coherent mean; stages with a static
   model), since one frame's own fit merges the bottom, its corners and the table; of those the inner tracker
   sees one, the start (:meth:`MeasuredTracker._start_candidates`: the farthest echo within 10 % of the
   strongest's magnitude, the rim excluded when the container height is known);
2. after them the stage learns the static model from those frames, leaving out the echo at the pre-pour
   surface (the range of ``reset(initial)``'s estimate when given, else the inner tracker's estimate);
3. from then on every frame's candidates (clutter-labelled ones excluded) go to the inner tracker's
   ``update_candidates`` with the last estimate's range as the stage's prior, weighted so that every echo
   within 12 dB of the strongest counts alike (learned static echoes at a fifth of that): the path's
   continuity, rate bound and monotone filling choose the surface, not the loudest echo.

Physics limits on every frame: no candidate beyond the bottom (radar height + 3 mm, and short of the bottom's
edge ring at sqrt(H^2 + a^2)); the edge ring sqrt(R^2 + a^2) of a resolved echo at R is not a surface (the
finite mirror's physical-optics pair). A frame left without any candidate repeats the last estimate at zero
confidence for up to ``coast_frames`` frames, then gives NaN.

Reported level: the range of the echo the tracker chose is smoothed by a constant-velocity Kalman filter
(``level_filter``; :class:`radareye.track.kalman.RangeFilter` with ``reset_m``): 2 mm per-frame measurement
noise and a white acceleration of ``filter_accel_m_per_s2`` (0.12 m/s^2: at 50 Hz the steady-state gains of
an alpha-beta filter with alpha 0.2, beta 0.02, a time constant of about five frames, and no lag on a steady
fill), re-initialized on the measurement whenever that lies more than ``filter_reset_m`` (1.5 cm) from the
prediction (the path moved to another echo: nothing is held or extrapolated). The resolved echo's range
jitters from frame to frame by a few millimetres while the stream and ripple disturb the surface; the filter
averages that out. The stage's prior and the surface's magnitude follow the unfiltered range.

Inner trackers without ``update_candidates`` get the spectrum itself and the stage refines the estimate:
the level of the candidate nearest the tracker's range (within ``refine_window_m``) replaces the tracker's.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from radareye.dsp.types import Spectrum
from radareye.estimate import LevelEstimate
from radareye.measure.base import Candidate, MeasureError, MeasureStage, candidates_to_arrays, surface_candidate
from radareye.track.base import level_cm_from_range, range_m_from_level
from radareye.track.kalman import RangeFilter


class MeasuredTracker:
    """Surface-measurement stage + tracker (see the module docstring).

    Args:
        stage: a built measurement stage (:func:`radareye.measure.make_stage`).
        tracker: a built tracker on the spectra's grid (:func:`radareye.track.base.make_tracker`).
        pre_frames: frames of the pre-pour scene the static model is learned from (0: no static model).
        pre_seconds: ... or fewer (at least 3) once they span this long [s] (0.18 s: 10 frames at 50 Hz, 6 at
            30 Hz, 4 at 20 Hz).
        refine_window_m: how far a candidate may be from a spectrum tracker's estimate to refine it [m].
        rim_guard_m: with the container height known, candidates of the pre-pour frames within this distance
            of the rim's range sqrt((H - h)^2 + a^2) are not offered to the tracker: the rim is often the
            strongest echo of an empty container and would start the path (a container filled to within
            ~1 cm of its rim before the capture starts is then not found until it moves) [m].
        beyond_bottom_m: candidates farther than the radar height plus this are never offered (a level below
            the bottom; allows for an error of the given radar height), nor any beyond the bottom's edge ring
            sqrt(H^2 + a^2) less half of ``ring_tol_m`` [m].
        coast_frames: frames in a row without any candidate for which the last estimate is repeated (at zero
            confidence) before the tracker itself decides (NaN with no candidates). 50 (1 s at 50 Hz): in the
            simulator's pre-pour frames the gripper moving in above an empty container hides the bottom's echo
            from the stage for up to 35 frames (10: 0.9 % of the pour suite's frames NaN, p95 0.33 cm as now).
        fallback_m: after the pre-pour frames, when no candidate lies within this distance of the tracked range
            the spectrum's peak within it is added as one, if its magnitude is at least a quarter of the
            surface echo's recent magnitude [m].
        weight_knee: after the pre-pour frames the tracker sees each candidate with the weight
            min(1, |A| / (weight_knee max |A|)): every resolved echo within that fraction (12 dB) of the
            strongest counts the same and continuity, the rate bound and monotone filling choose the surface.
            Weighted by the amplitude itself, a path that followed a stronger interferer from the pour's start
            outscored the surface's and the best path flipped to it (independent synthesizer, +6 dB interferer
            at 0 deg crossing the surface: pouring p95 6.4 cm by amplitude, 0.29 cm with equal weights; +12 dB:
            7.4 -> 0.72 cm); equal weights for all (knee 0) let noise-level echoes count as much at low SNR.
        static_weight: the weight factor of a candidate within ``static_match_m`` [m] of a learned static echo
            (the stage reports a changed static echo near the tracked surface as an echo; a path must not
            settle on a fixed range).
        ring_tol_m: a candidate within this distance [m] of sqrt(R^2 + a^2) for a nearer candidate at R is the
            finite mirror's edge ring and left out (0: kept); also the margin of the bottom's own ring.
        start_rel: pre-pour frames offer the tracker only the farthest candidate whose magnitude is at least
            this fraction of the strongest's (see :meth:`_start_candidates`); 0: all of them.
        start_local_rel: ... and not below this fraction of an echo less than one range bin nearer (0: off).
        support_m: coasting repeats the last estimate that had a candidate within this distance [m] (the
            tracker's gate): one the tracker's path carried away from every echo is not held for ``coast_frames``
            (simulator, +10 dB interferers: 2.6 cm held for 45 frames of an empty container).
        level_filter: smooth the reported range (see the module docstring); False: the chosen echo's range.
        filter_accel_m_per_s2: the filter's white-acceleration standard deviation [m/s^2].
        filter_reset_m: a measurement this far [m] from the filter's prediction re-initializes it.
    """

    def __init__(
        self,
        stage: MeasureStage,
        tracker: Any,
        pre_frames: int = 10,
        pre_seconds: float = 0.18,
        refine_window_m: float = 0.02,
        rim_guard_m: float = 0.01,
        beyond_bottom_m: float = 0.003,
        coast_frames: int = 50,
        fallback_m: float = 0.01,
        weight_knee: float = 0.25,
        static_weight: float = 0.2,
        static_match_m: float = 5e-4,
        ring_tol_m: float = 1e-3,
        start_rel: float = 0.1,
        start_local_rel: float = 0.25,
        support_m: float = 0.006,
        level_filter: bool = True,
        filter_accel_m_per_s2: float = 0.12,
        filter_reset_m: float = 0.015,
    ):
        self.stage = stage
        self.tracker = tracker
        self.grid = tracker.grid
        self.geometry = tracker.geometry
        self.pre_frames = int(pre_frames)
        self.pre_seconds = float(pre_seconds)
        self.refine_window_m = float(refine_window_m)
        self.rim_guard_m = float(rim_guard_m)
        self.beyond_bottom_m = float(beyond_bottom_m)
        self.coast_frames = int(coast_frames)
        self.fallback_m = float(fallback_m)
        self._peaks_near: MeasureStage | None = None
        cfg = getattr(stage, "cfg", None)
        if cfg is not None and self.grid is not None:
            from radareye.measure.peak import PeakStage

            self._peaks_near = PeakStage(cfg, self.grid, self.geometry, n_peaks=1, search_bins=0.25)
        self.start_rel = float(start_rel)
        self.start_local_rel = float(start_local_rel)
        self.stage_bin_m = float(getattr(stage, "bin_m", 0.0416))
        self.weight_knee = float(weight_knee)
        self.static_weight = float(static_weight)
        self.static_match_m = float(static_match_m)
        self.ring_tol_m = float(ring_tol_m)
        self.support_m = float(support_m)
        self.level_filter = bool(level_filter)
        self.filter_accel_m_per_s2 = float(filter_accel_m_per_s2)
        self.filter_reset_m = float(filter_reset_m)
        h = float(self.geometry.radar_height_m)
        a = self.geometry.container_radius_m
        self._r_max_m = h + self.beyond_bottom_m
        if a is not None and self.ring_tol_m > 0:
            self._r_max_m = min(self._r_max_m, math.hypot(h, float(a)) - 0.5 * self.ring_tol_m)
        self._probe_static = type(stage).learn_static is not MeasureStage.learn_static
        h_c = getattr(self.geometry, "container_height_m", None)
        self._rim_range_m = (
            math.hypot(self.geometry.radar_height_m - h_c, self.geometry.container_radius_m)
            if h_c is not None and self.geometry.container_radius_m is not None
            else math.nan
        )
        self.name = f"{getattr(stage, 'name', 'stage')}+{getattr(tracker, 'name', 'tracker')}"
        self._candidate_input = hasattr(tracker, "update_candidates")
        self.reset(None)

    def set_waveform(self, freqs_hz: np.ndarray, spacing_m: float) -> None:
        """Forwarded to the inner tracker (its own refinements, if any)."""
        if hasattr(self.tracker, "set_waveform"):
            self.tracker.set_waveform(freqs_hz, spacing_m)

    def reset(self, initial: LevelEstimate | None = None) -> None:
        """Forget everything; ``initial`` (the pre-pour level) is passed to the inner tracker and, when valid,
        names the surface echo the static model leaves out."""
        self.tracker.reset(initial)
        self.stage.reset()
        self._pre: list[Spectrum] = []
        self._learned = self.pre_frames <= 0
        self._initial_range_m = math.nan
        if initial is not None and initial.valid:
            r = (
                initial.range_m
                if math.isfinite(initial.range_m)
                else range_m_from_level(initial.level_cm, self.geometry)
            )
            self._initial_range_m = float(r)
        self._prior_m: float | None = None if math.isnan(self._initial_range_m) else self._initial_range_m
        self._last_est: LevelEstimate | None = None
        self._start_range_m = math.nan
        self._surface_mag = 0.0
        self._coast_left = 0
        self._filter = (
            RangeFilter(meas_std_m=0.002, accel_std_m_per_s2=self.filter_accel_m_per_s2, reset_m=self.filter_reset_m)
            if self.level_filter
            else None
        )

    def _pre_pour_candidates(self, spectrum: Spectrum) -> list[Candidate] | None:
        """Candidates of a pre-pour frame from the static echoes of all pre-pour frames so far (their coherent
        mean, fitted at the stage's static model order): one frame's own fit, without the clutter model, often
        merges the bottom, its corners and the table into one biased echo. None when the stage has no static
        model or no complete frame is in."""
        complete = [s for s in self._pre if s.complete]
        if not self._probe_static or not complete:
            return None
        try:
            # (a single frame is fitted as two copies of itself: its noise level then comes from the residual)
            model = self.stage.learn_static(complete * 2 if len(complete) == 1 else complete, surface_range_m=None)
        except MeasureError:
            return None
        if model is None:
            return None
        self.stage.reset()  # a probe only: measure() must not use a half-learned model
        amps = np.abs(np.asarray(model.amplitudes)).mean(axis=1) if model.size else np.zeros(0)
        return [
            Candidate(float(r), float(a), complex(amp))
            for r, a, amp in zip(model.ranges_m, model.angles_rad, amps, strict=True)
        ]

    def _drop_edge_rings(self, cands: list[Candidate]) -> list[Candidate]:
        """Leave out the edge ring of a resolved surface echo: the liquid surface is a finite mirror of the
        opening's radius a, whose physical-optics echo is the specular point at R and the ring of its edge at
        sqrt(R^2 + a^2) (about a^2 / 2R = 3 mm behind at 0.27 m, comparable in strength). A candidate that lies
        within ``ring_tol_m`` of that range for a nearer candidate is that candidate's ring, not a surface."""
        a = self.geometry.container_radius_m
        if self.ring_tol_m <= 0 or a is None or len(cands) < 2:
            return cands
        r = np.array([c.range_m for c in cands])
        ring = np.sqrt(r**2 + float(a) ** 2)  # [C]: the ring range of each candidate
        is_ring = (np.abs(r[:, None] - ring[None, :]) <= self.ring_tol_m).any(axis=1)
        return [c for c, drop in zip(cands, is_ring, strict=True) if not drop]

    def _pre_done(self) -> bool:
        """Whether the pre-pour period is over: ``pre_frames`` frames, or at least three spanning
        ``pre_seconds`` (a slow frame rate must not stretch the "static" period into the pour)."""
        n = len(self._pre)
        if n >= self.pre_frames:
            return True
        if n < 3 or self.pre_seconds <= 0:
            return False
        span = float(self._pre[-1].time_s) - float(self._pre[0].time_s)
        return math.isfinite(span) and span >= self.pre_seconds

    def _start_candidates(self, cands: list[Candidate], loudest: float = 0.0) -> list[Candidate]:
        """Pre-pour frames: the one candidate the surface's path starts from. Water is opaque, so everything
        the radar sees nearer than the surface is above it (rim, gripper, source container) and the surface
        is the farthest echo not beyond the bottom (those were removed before): the farthest candidate whose
        magnitude is at least ``start_rel`` of the strongest's, ``loudest`` included (the magnitude of the
        strongest echo in the tracker's window before the rim and the echoes beyond the bottom were removed;
        a frame whose only remaining echoes are weak has no start: NaN rather than a made-up level). The
        strongest would be the rim of many empty containers (edge diffraction of the whole ring, in phase at
        one range)."""
        if not cands or self.start_rel <= 0.0:
            return cands
        floor = self.start_rel * max(loudest, max(abs(c.amplitude) for c in cands))
        strong = [c for c in cands if abs(c.amplitude) >= floor]
        if not strong:
            return []
        if self.start_local_rel > 0.0:
            # an echo within one range bin behind a much stronger one is that echo's model error (a pair the
            # data do not resolve, split by the fit), not a surface the stronger one hides
            cell = self.stage_bin_m
            strong = [
                c
                for c in strong
                if not any(
                    0.0 < c.range_m - d.range_m <= cell and abs(c.amplitude) < self.start_local_rel * abs(d.amplitude)
                    for d in cands
                )
            ]
        return [max(strong, key=lambda c: c.range_m)]

    def _weights(self, ranges_m: np.ndarray, amps: np.ndarray) -> np.ndarray:
        """Weights of the candidates in the path's cost (float [C], in [0, 1]): min(1, |A| / (knee max |A|)), so
        every echo within ``weight_knee`` of the strongest counts alike; a candidate at the range of a learned
        static echo (within ``static_match_m``; the stage reports a static echo whose amplitude changed as an
        echo near the tracked surface) gets ``static_weight`` of that."""
        w = np.minimum(1.0, amps / (self.weight_knee * amps.max())) if self.weight_knee > 0 else np.ones_like(amps)
        static = getattr(getattr(self.stage, "static", None), "ranges_m", None)
        if static is not None and np.size(static):
            near = np.abs(ranges_m[:, None] - np.asarray(static, dtype=np.float64)[None, :]).min(axis=1)
            w = np.where(near <= self.static_match_m, w * self.static_weight, w)
        return w

    def update(self, spectrum: Spectrum) -> LevelEstimate:
        """One frame -> level estimate (NaN when none)."""
        cands: list[Candidate] | None = None
        if not self._learned:
            self._pre.append(spectrum)
            cands = self._pre_pour_candidates(spectrum)
        if cands is None:
            cands = self.stage.measure(spectrum, self._prior_m)
        loudest = 0.0  # the start's significance floor counts the rim and the table too (in the grid's window)
        if not self._learned:
            r_lo = float(np.min(self.grid.ranges_m))
            loudest = max((abs(c.amplitude) for c in cands if c.range_m >= r_lo), default=0.0)
        # a surface is never beyond the container's bottom (level >= 0): echoes past it are the table, the
        # bottom's edge ring (at sqrt(H^2 + a^2), 2-3 mm beyond H) or the bottom seen through a low-loss liquid
        cands = self._drop_edge_rings([c for c in cands if c.range_m <= self._r_max_m])
        if not self._learned:
            if math.isfinite(self._rim_range_m):
                # pre-pour frames have no clutter model yet: the rim (often the strongest echo, at a range the
                # mount fixes) must not become the start of the surface's path
                cands = [c for c in cands if abs(c.range_m - self._rim_range_m) > self.rim_guard_m]
            cands = self._start_candidates(cands, loudest)
            if cands:
                self._start_range_m = cands[0].range_m
        if self._learned and self._prior_m is not None and self._peaks_near is not None:
            prior = float(self._prior_m)
            if not any(abs(c.range_m - prior) <= self.fallback_m and c.label != "clutter" for c in cands):
                # the stage resolved nothing near the surface this frame (e.g. a strong echo just outside its
                # band spoilt the fit): the spectrum's peak next to the prior stands in
                floor = 0.25 * self._surface_mag  # a noise peak is no stand-in
                cands = cands + [
                    c
                    for c in self._peaks_near.measure(spectrum, prior)
                    if abs(c.range_m - prior) <= self.fallback_m
                    and abs(c.amplitude) >= floor
                    and c.range_m <= self._r_max_m  # the physics limits hold for the stand-in too
                ]
        if self._candidate_input:
            ranges, angles, amps = candidates_to_arrays(cands)
            if self._learned and amps.size:
                amps = self._weights(ranges, amps)
            est = self.tracker.update_candidates(ranges, angles, amps, spectrum.time_s)
            if not est.valid and self._coast_left > 0 and self._last_est is not None:
                # no usable echo this frame (e.g. the surface's echo scattered by the stream): the last
                # estimate stands for at most ``coast_frames`` frames in a row, at zero confidence
                self._coast_left -= 1
                last = self._last_est
                return LevelEstimate(last.level_cm, last.bin, 0.0, last.range_m)
        else:
            est = self.tracker.update(spectrum)
            if est.valid:
                best = surface_candidate(cands, est.range_m, self.refine_window_m)
                if best is not None:
                    est = LevelEstimate(
                        level_cm_from_range(best.range_m, self.geometry), est.bin, est.confidence, best.range_m
                    )
        if est.valid:
            self._prior_m = est.range_m
            near = [abs(c.amplitude) for c in cands if abs(c.range_m - est.range_m) <= 1e-4]
            if near:  # the magnitude of the echo taken as the surface (slowly followed)
                m = max(near)
                self._surface_mag = m if self._surface_mag == 0.0 else 0.9 * self._surface_mag + 0.1 * m
            self._coast_left = self.coast_frames
            # an estimate without a candidate near it (the path's cell moved away from every echo, e.g. onto
            # another path) is reported but not repeated while the frames that follow have no echo
            supported = any(abs(c.range_m - est.range_m) <= self.support_m for c in cands)
            est = self._smoothed(est, float(spectrum.time_s))
            if supported or self._last_est is None:
                self._last_est = est
        if not self._learned and self._pre_done():
            surface = self._initial_range_m if math.isfinite(self._initial_range_m) else self._prior_m
            if not math.isfinite(self._initial_range_m) and math.isfinite(self._start_range_m):
                # the start rule on the static fit of all pre-pour frames (the last frame's candidates), not
                # the path's cell: the path may still sit where fewer frames pointed
                surface = self._start_range_m
            if len(self._pre) >= 2:
                self.stage.learn_static(self._pre, surface_range_m=surface)
            self._pre = []
            self._learned = True
        return est

    def _smoothed(self, est: LevelEstimate, time_s: float) -> LevelEstimate:
        """``est`` with its range through the level filter (the level moves with the range: the surface's
        specular path, level = H - range); unchanged without the filter or a finite time."""
        if self._filter is None or not math.isfinite(time_s):
            return est
        r, _ = self._filter.update(float(est.range_m), time_s)
        return LevelEstimate(est.level_cm - 100.0 * (r - est.range_m), est.bin, est.confidence, r)

    def path(self) -> np.ndarray:
        """The inner tracker's path (int [T, 2])."""
        return self.tracker.path()
