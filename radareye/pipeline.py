"""Raw ADC frame -> liquid level: beamforming, clutter suppression and a tracker, in one object.

Used by ``radareye track``, the benchmarks and the live view, so that recorded, simulated and live data go
through exactly the same code::

    pipe = Pipeline(cfg, geometry, tracker="physics")
    for frame in source:
        est = pipe.process(frame)        # LevelEstimate; est.level_cm is NaN when there is none

Frames with lost bytes (``RadarFrame.lost_bytes > 0``: zero-filled in transport) are *skipped*: no
spectrum is formed, neither the clutter filter nor the tracker sees them (a zero-filled chirp would enter
the clutter background and pull the path), and :meth:`Pipeline.process` returns ``LevelEstimate.none()``
(NaN: the CLI writes an empty level). The tracker's next update then spans the gap (its rate bound uses the
frames' times). An all-zero frame (a dead capture, nothing was measured) is skipped the same way: after a
clutter filter it would otherwise turn into the negated background and produce a made-up level. A frame with a
non-finite sample (NaN or inf: not from an ADC, but possible in a float capture such as an HDF5 export) is
skipped the same way: it would poison the clutter filter's background for good and has no least-squares fit.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from typing import Any

import numpy as np

from radareye.config import RadarConfig
from radareye.dsp.beamform import Beamformer, default_grid
from radareye.dsp.clutter import ClutterFilter, make_clutter
from radareye.dsp.types import AoaTofGrid, MountGeometry, Spectrum
from radareye.estimate import LevelEstimate
from radareye.frame import RadarFrame
from radareye.track.base import Tracker, make_tracker

#: The measurement stage a tracker gets by default (``Pipeline(measure="auto")``, ``radareye track``): the
#: physics tracker follows the echoes the model-based stage resolves inside a range bin (issue #10, pour suite
#: of the simulator, 10 seeds: 0.166 vs 0.363 cm median and 1.37 vs 1.84 cm max; independent synthesizer, a
#: +6 dB interferer crossing the surface at 14 deg: 0.08 vs 0.86 cm median). Baselines stay on the spectrum.
DEFAULT_MEASURE: dict[str, str] = {"physics": "esprit"}


class Pipeline:
    """Beamformer + clutter filter + tracker for one waveform and mount.

    Args:
        cfg: the waveform of the frames.
        geometry: the mount (range -> level, default grid).
        tracker: a registered tracker name (:data:`radareye.track.base.TRACKERS`) or a built tracker on
            ``grid``.
        clutter: ``"auto"`` (default: ``"adaptive"`` without a measurement stage, ``"none"`` with one),
            ``None``/``"none"`` (no suppression), a :data:`radareye.dsp.clutter.CLUTTER_FILTERS` name
            (options in ``clutter_options``) or a built filter with ``update(r) -> r``. Default
            ``"adaptive"`` without a stage (the surface-excluding background: learns rim, table and leakage, never the
            surface; on the simulated pours 0.26 cm median while pouring with it against 1.3 cm without), the
            same default as ``radareye track``.
        grid: the AoA-ToF grid; default :func:`radareye.dsp.beamform.default_grid` for ``geometry``.
        tracker_options: keyword options of the tracker (when ``tracker`` is a name).
        window: the beamformer's sample window, ``"hann"`` (default: range sidelobes at -31 dB instead of the
            rectangular window's -13 dB, so a strong interferer two bins away no longer reshapes the surface's
            peak; the price is a main lobe twice as wide) or ``"none"``.
        clutter_options: keyword options of the clutter filter (when ``clutter`` is a name).
        measure: a surface-measurement stage (:data:`radareye.measure.STAGES` name, e.g. ``"esprit"``) between
            beamforming and the tracker (:class:`radareye.measure.driver.MeasuredTracker`); None or ``"none"``:
            the tracker works on the spectrum; ``"auto"`` (default): the tracker's default stage,
            :data:`DEFAULT_MEASURE` (``physics`` -> ``esprit``; the baselines and trackers given as objects
            work on the spectrum). With a stage the clutter default is ``"none"`` (the stage models the static
            clutter itself).
        measure_options: keyword options of the stage (when ``measure`` is given).
        driver_options: keyword options of the :class:`radareye.measure.driver.MeasuredTracker` that joins the
            stage and the tracker (when ``measure`` is given).

    Attributes:
        last_spectrum: the :class:`Spectrum` of the last processed frame (None after a skipped one).
    """

    def __init__(
        self,
        cfg: RadarConfig,
        geometry: MountGeometry,
        tracker: str | Tracker = "physics",
        clutter: str | ClutterFilter | None = "auto",
        grid: AoaTofGrid | None = None,
        tracker_options: dict[str, Any] | None = None,
        window: str = "hann",
        clutter_options: dict[str, Any] | None = None,
        measure: str | None = "auto",
        measure_options: dict[str, Any] | None = None,
        driver_options: dict[str, Any] | None = None,
    ) -> None:
        self.cfg = cfg
        self.geometry = geometry
        self.grid = grid if grid is not None else default_grid(cfg, geometry)
        if measure == "auto":
            measure = DEFAULT_MEASURE.get(tracker) if isinstance(tracker, str) else None
        elif measure == "none":
            measure = None
        self.measure = measure
        if isinstance(clutter, str) and clutter == "auto":
            staged = measure or getattr(tracker, "stage", None) is not None  # a MeasuredTracker given built
            clutter = "none" if staged else "adaptive"
        if clutter is None or clutter == "none":
            self.clutter: ClutterFilter | None = None
        elif isinstance(clutter, str):
            self.clutter = make_clutter(clutter, cfg, geometry, **(clutter_options or {}))
        else:
            self.clutter = clutter
        self.beamformer = Beamformer(cfg, self.grid, window=window, clutter=self.clutter)
        if isinstance(tracker, str):
            self.tracker = make_tracker(tracker, self.grid, geometry, **(tracker_options or {}))
        else:
            if tracker.grid.shape != self.grid.shape:
                raise ValueError(f"tracker built for grid {tracker.grid.shape}, pipeline grid is {self.grid.shape}")
            self.tracker = tracker
        if measure:
            from radareye.measure.base import make_stage
            from radareye.measure.driver import MeasuredTracker

            stage = make_stage(measure, cfg, self.grid, geometry, **(measure_options or {}))
            self.tracker = MeasuredTracker(stage, self.tracker, **(driver_options or {}))
        self.tracker.set_waveform(cfg.freqs_hz, self.beamformer.spacing_m)
        self.last_spectrum: Spectrum | None = None
        self.frames_skipped = 0

    def reset(self, initial: LevelEstimate | None = None) -> None:
        """Start over: the tracker from ``initial`` (or its own start), the clutter filter's learnt state."""
        self.tracker.reset(initial)
        if self.clutter is not None and hasattr(self.clutter, "reset"):
            self.clutter.reset()
        self.last_spectrum = None
        self.frames_skipped = 0

    def spectrum(self, frame: RadarFrame) -> Spectrum:
        """The frame's AoA-ToF spectrum (chirps combined, clutter filter updated)."""
        return self.beamformer.process(frame)

    def process(self, frame: RadarFrame) -> LevelEstimate:
        """One raw frame -> its level estimate (NaN for frames with lost bytes, all-zero or non-finite samples;
        see the module docstring)."""
        if not frame.complete or not frame.adc.any() or not np.isfinite(frame.adc).all():
            self.last_spectrum = None
            self.frames_skipped += 1
            return LevelEstimate.none()
        spec = self.beamformer.process(frame)
        self.last_spectrum = spec
        return self.tracker.update(spec)

    def run(self, frames: Iterable[RadarFrame]) -> Iterator[tuple[RadarFrame, LevelEstimate]]:
        """(frame, estimate) for every frame of ``frames``, in order."""
        for frame in frames:
            yield frame, self.process(frame)
