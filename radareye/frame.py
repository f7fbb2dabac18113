"""The frame contract shared by every source, the pipeline and the simulator."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from radareye.config import RadarConfig


@dataclass(frozen=True, eq=False)
class RadarFrame:
    """One radar frame.

    Attributes:
        index: frame number from the start of the capture (0-based; a lost frame keeps its number).
        time_s: time of the frame's first chirp [s] from the capture start (index * frame period for
            replayed captures, the host clock for live ones).
        adc: complex64 array of shape [chirps, rx, samples]: chirps in transmit order (loop-major,
            ``loop * chirps_per_loop + chirp``), enabled receivers in channelCfg order, ADC samples in ADC
            counts (I + jQ).
        lost_bytes: bytes of this frame that never arrived and were zero-filled (0 for a complete frame).
    """

    index: int
    time_s: float
    adc: np.ndarray
    lost_bytes: int = 0

    @property
    def complete(self) -> bool:
        """True when no byte of the frame was lost."""
        return self.lost_bytes == 0


@runtime_checkable
class FrameSource(Protocol):
    """A configuration plus an iterator of frames.

    Sources are context managers; ``close()`` releases files, ports and sockets and may be called twice.
    """

    config: RadarConfig

    def __iter__(self) -> Iterator[RadarFrame]: ...

    def close(self) -> None: ...
