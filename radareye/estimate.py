"""What a tracker reports per frame."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class LevelEstimate:
    """One frame's liquid-level estimate.

    Attributes:
        level_cm: liquid height above the container's inner bottom [cm]; NaN when no estimate could be
            made (the CLI writes an empty field then, never a made-up number).
        bin: (angle index, range index) of the spectrum cell the estimate came from; (-1, -1) when none.
        confidence: 0..1, how much the estimate is to be trusted (tracker-specific, documented there).
        range_m: one-way range of the surface echo [m] after refinement; NaN when none.
    """

    level_cm: float
    bin: tuple[int, int] = (-1, -1)
    confidence: float = 0.0
    range_m: float = math.nan

    @property
    def valid(self) -> bool:
        return math.isfinite(self.level_cm)

    @staticmethod
    def none() -> LevelEstimate:
        """The estimate of a frame where nothing could be measured."""
        return LevelEstimate(math.nan)
