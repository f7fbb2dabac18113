"""A measurement stage in front of a tracker, behind the tracker interface (drop-in for ``Pipeline``).

:class:`MeasuredTracker` quacks like a :class:`radareye.track.base.Tracker` (``grid``, ``set_waveform``,
``reset``, ``update(spectrum) -> LevelEstimate``, ``path``), so ``Pipeline(cfg, geometry,
tracker=MeasuredTracker(stage, tracker))`` runs beamforming -> surface measurement -> tracking::

    stage = make_stage("esprit", cfg, grid, geometry)
    inner = make_tracker("physics", grid, geometry)
    pipe = Pipeline(cfg, geometry, tracker=MeasuredTracker(stage, inner), grid=grid)

Per frame:

1. the first ``pre_frames`` frames are the pre-pour (static) scene: they are kept, and the stage measures
   them without a clutter model; the inner tracker sees their candidates (its static initialization);
2. after them the stage learns the static model from those frames, leaving out the echo at the pre-pour
   surface (the range of ``reset(initial)``'s estimate when given, else the inner tracker's estimate);
3. from then on every frame's candidates (clutter-labelled ones excluded) go to the inner tracker's
   ``update_candidates`` with the last estimate's range as the stage's prior.

Inner trackers without ``update_candidates`` get the spectrum itself and the stage refines the estimate:
the level of the candidate nearest the tracker's range (within ``refine_window_m``) replaces the tracker's.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from radareye.dsp.types import Spectrum
from radareye.estimate import LevelEstimate
from radareye.measure.base import MeasureStage, candidates_to_arrays, surface_candidate
from radareye.track.base import level_cm_from_range, range_m_from_level


class MeasuredTracker:
    """Surface-measurement stage + tracker (see the module docstring).

    Args:
        stage: a built measurement stage (:func:`radareye.measure.make_stage`).
        tracker: a built tracker on the spectra's grid (:func:`radareye.track.base.make_tracker`).
        pre_frames: frames of the pre-pour scene the static model is learned from (0: no static model).
        refine_window_m: how far a candidate may be from a spectrum tracker's estimate to refine it [m].
    """

    def __init__(self, stage: MeasureStage, tracker: Any, pre_frames: int = 10, refine_window_m: float = 0.02):
        self.stage = stage
        self.tracker = tracker
        self.grid = tracker.grid
        self.geometry = tracker.geometry
        self.pre_frames = int(pre_frames)
        self.refine_window_m = float(refine_window_m)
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

    def update(self, spectrum: Spectrum) -> LevelEstimate:
        """One frame -> level estimate (NaN when none)."""
        if not self._learned:
            self._pre.append(spectrum)
        cands = self.stage.measure(spectrum, self._prior_m)
        if self._candidate_input:
            ranges, angles, amps = candidates_to_arrays(cands)
            est = self.tracker.update_candidates(ranges, angles, amps, spectrum.time_s)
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
        if not self._learned and len(self._pre) >= self.pre_frames:
            surface = self._initial_range_m if math.isfinite(self._initial_range_m) else self._prior_m
            if len(self._pre) >= 2:
                self.stage.learn_static(self._pre, surface_range_m=surface)
            self._pre = []
            self._learned = True
        return est

    def path(self) -> np.ndarray:
        """The inner tracker's path (int [T, 2])."""
        return self.tracker.path()
