"""``smooth``: the paper's envelope-smoothing baseline, the average of the top-5 peak positions across
consecutive frames.

Each frame's range envelope is the spectrum's maximum over angle (float [n_range]); its local maxima are
the frame's peaks. The estimate at frame t pools the peaks of the last ``window_frames`` frames (default 5),
keeps the ``top_n`` (default 5) highest of them (fewer while the window is still filling: as many as frames
in it, so a lone frame is not averaged with its own sidelobes) and averages their (parabolically refined)
ranges with equal weight. When the surface is the strongest echo in every frame of the window this is a
5-frame moving average of the peak range; an interferer that is stronger in some frames pulls the average
towards it (that is the baseline's weakness). ``bin`` reports the cell of the strongest peak of the current
frame; confidence is 1 - (spread of the averaged ranges / the grid's range span), clipped to 0..1.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from radareye.dsp import refine as _dsp
from radareye.dsp.types import AoaTofGrid, MountGeometry, Spectrum
from radareye.estimate import LevelEstimate
from radareye.track.base import Tracker, spectrum_usable
from radareye.track.peak import local_maxima


class SmoothTracker(Tracker):
    """Top-N peak averaging over a window of frames.

    Args:
        grid, geometry: see :class:`radareye.track.base.Tracker`.
        window_frames: consecutive frames pooled (default 5).
        top_n: peaks averaged (default 5).
    """

    def __init__(self, grid: AoaTofGrid, geometry: MountGeometry, window_frames: int = 5, top_n: int = 5) -> None:
        super().__init__(grid, geometry)
        if window_frames < 1 or top_n < 1:
            raise ValueError(f"window_frames and top_n must be >= 1, got {window_frames}, {top_n}")
        self.window_frames = int(window_frames)
        self.top_n = int(top_n)
        self._ranges = np.asarray(grid.ranges_m, dtype=np.float64)
        self._span_m = float(self._ranges[-1] - self._ranges[0]) or 1.0
        self.reset(None)

    def reset(self, initial: LevelEstimate | None = None) -> None:
        self._bins = []
        self._window: deque[tuple[np.ndarray, np.ndarray]] = deque(maxlen=self.window_frames)

    def update(self, spectrum: Spectrum) -> LevelEstimate:
        power = self._check(spectrum)
        if not spectrum_usable(power):
            self._bins.append((-1, -1))
            return LevelEstimate.none()
        env = power.max(axis=0).astype(np.float64)
        peaks = local_maxima(env)[: self.top_n]
        ranges = np.empty(peaks.shape[0])
        heights = np.empty(peaks.shape[0])
        for k, j in enumerate(peaks):
            frac, h = _dsp.parabolic_peak(env, int(j))
            ranges[k] = np.interp(frac, np.arange(self._ranges.shape[0]), self._ranges)
            heights[k] = h / env[peaks[0]]  # relative to the frame's own maximum: frames weigh alike
        self._window.append((ranges, heights))
        all_r = np.concatenate([r for r, _ in self._window])
        all_h = np.concatenate([h for _, h in self._window])
        top = np.argsort(-all_h, kind="stable")[: min(self.top_n, len(self._window))]
        r = float(all_r[top].mean())
        j0 = int(peaks[0])
        i0 = int(np.argmax(power[:, j0]))
        self._bins.append((i0, j0))
        conf = 1.0 - float(all_r[top].std()) / self._span_m
        return self._estimate(i0, j0, r, conf)
