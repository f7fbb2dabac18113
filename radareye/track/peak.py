"""``peak``: the paper's peak detection, the argmax of each spectrum.

The estimate is the cell of the spectrum's maximum (inside the container's opening when ``opening_window``
is on, the default off: the paper's baseline looks at the whole grid), refined below the cell with
``refine`` (:class:`radareye.track.refine.RangeRefiner`). Confidence: the ratio of the maximum to the
second-highest local maximum along range at that angle, mapped to 0..1 as 1 - second / first (0 when two
echoes are equally strong). No memory: a stronger echo anywhere takes the estimate.
"""

from __future__ import annotations

import numpy as np

from radareye.dsp.types import AoaTofGrid, MountGeometry, Spectrum
from radareye.estimate import LevelEstimate
from radareye.track.base import Tracker, opening_mask, spectrum_usable
from radareye.track.refine import RangeRefiner


def local_maxima(profile: np.ndarray) -> np.ndarray:
    """Indices of the strict local maxima of a 1-D profile [n] (end points count when above their single
    neighbour), sorted by decreasing height. int64 [n_peaks]."""
    v = np.asarray(profile, dtype=np.float64)
    if v.shape[0] == 1:
        return np.zeros(1, dtype=np.int64)
    left = np.concatenate(([-np.inf], v[:-1]))
    right = np.concatenate((v[1:], [-np.inf]))
    idx = np.flatnonzero((v > left) & (v >= right))
    return idx[np.argsort(-v[idx], kind="stable")]


class PeakTracker(Tracker):
    """Argmax of every spectrum.

    Args:
        grid, geometry: see :class:`radareye.track.base.Tracker`.
        refine: sub-cell refinement (default ``"parabolic"``).
        opening_window: only consider cells inside the container's opening (default False, the paper's).
    """

    def __init__(
        self,
        grid: AoaTofGrid,
        geometry: MountGeometry,
        refine: str | None = "parabolic",
        opening_window: bool = False,
    ) -> None:
        super().__init__(grid, geometry)
        self.refiner = RangeRefiner(refine, grid, geometry)
        self.opening_window = bool(opening_window)
        self._invalid = ~opening_mask(grid, geometry) if opening_window else None

    def reset(self, initial: LevelEstimate | None = None) -> None:
        self._bins = []
        self.refiner.reset()

    def _argmax(self, power: np.ndarray) -> tuple[int, int]:
        p = power
        if self._invalid is not None:
            p = np.where(self._invalid, -np.inf, power)
        i, j = divmod(int(np.argmax(p)), p.shape[1])
        return i, j

    def update(self, spectrum: Spectrum) -> LevelEstimate:
        power = self._check(spectrum)
        if not spectrum_usable(power):
            self._bins.append((-1, -1))
            return LevelEstimate.none()
        i, j = self._argmax(power)
        peaks = local_maxima(power[i])
        second = float(power[i, peaks[1]]) if peaks.shape[0] > 1 else 0.0
        conf = 1.0 - second / float(power[i, j]) if power[i, j] > 0 else 0.0
        self._bins.append((i, j))
        return self._estimate(i, j, self.refiner.refine(spectrum, i, j), conf)
